//! Desktop training for hcmpc (std).
