//! The shapes the trainer compiles the core's const-generic types at: the policy's observation
//! layout and the hidden widths of f_θ and μ_φ, with the one dispatch from a configuration's
//! widths to code instantiated at them.
//!
//! The core's networks are arrays whose sizes the compiler knows (no allocation on the
//! control path), so a width read from a configuration can only pick among the instantiations
//! built into the trainer: [`DYNAMICS_SHAPES`] x [`POLICY_SHAPES`], which the configuration
//! checks against and [`dispatch`] matches on. A new width is one entry in the macro call at
//! the bottom.

use hcmpc_core::policy::ObservationKind;

/// The policy's observation layout: Reacher-v5's 10 values and the first obstacle's offset
/// and radius (`task::observation` is the simulator's side of the same layout).
pub const OBSERVATION: ObservationKind = ObservationKind::Reacher13;

/// Length of [`OBSERVATION`]: the policy's input size, O of the core's `Controller<O, …>`,
/// and the simulator's observation length.
pub const OBS: usize = OBSERVATION.dim();

/// Work generic over the compiled widths: f_θ's hidden layers `H1`, `H2` and μ_φ's `P1`,
/// `P2`. [`dispatch`] calls [`at`](Self::at) with the configuration's widths.
pub trait AtShapes {
    /// What the work returns.
    type Output;
    /// Runs the work at one compiled instantiation.
    fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
        self,
    ) -> anyhow::Result<Self::Output>;
}

/// Writes the shape lists and the dispatch from one list of widths, so that they cannot
/// disagree. The policy's list is passed along whole into each dynamics arm.
macro_rules! compiled {
    (dynamics: [$([$h1:literal, $h2:literal]),+ $(,)?], policy: $policies:tt $(,)?) => {
        /// f_θ hidden widths the trainer is compiled for.
        pub const DYNAMICS_SHAPES: &[[usize; 2]] = &[$([$h1, $h2]),+];
        /// μ_φ hidden widths the trainer is compiled for.
        pub const POLICY_SHAPES: &[[usize; 2]] = &compiled!(@list $policies);

        /// Runs `job` at the widths of f_θ (`dynamics.hidden`) and μ_φ (`policy.hidden`); a
        /// width the trainer is not compiled for is refused naming its key.
        pub fn dispatch<J: AtShapes>(dynamics: [usize; 2], policy: [usize; 2], job: J) -> anyhow::Result<J::Output> {
            match dynamics {
                $([$h1, $h2] => compiled!(@policy policy, job, $h1, $h2, $policies),)+
                d => anyhow::bail!("key `dynamics.hidden` = {d:?} is not a compiled size"),
            }
        }
    };
    (@list [$([$p1:literal, $p2:literal]),+ $(,)?]) => { [$([$p1, $p2]),+] };
    (@policy $policy:ident, $job:ident, $h1:literal, $h2:literal, [$([$p1:literal, $p2:literal]),+ $(,)?]) => {
        match $policy {
            $([$p1, $p2] => $job.at::<$h1, $h2, $p1, $p2>(),)+
            p => anyhow::bail!("key `policy.hidden` = {p:?} is not a compiled size"),
        }
    };
}

compiled! {
    dynamics: [[16, 16], [64, 64], [500, 500]],
    policy: [[16, 16], [32, 32], [64, 64]],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records the widths it was instantiated at.
    struct Widths;

    impl AtShapes for Widths {
        type Output = [usize; 4];
        fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
            self,
        ) -> anyhow::Result<[usize; 4]> {
            Ok([H1, H2, P1, P2])
        }
    }

    #[test]
    fn every_listed_shape_dispatches_to_its_instantiation_and_no_other() {
        for &d in DYNAMICS_SHAPES {
            for &p in POLICY_SHAPES {
                assert_eq!(dispatch(d, p, Widths).unwrap(), [d[0], d[1], p[0], p[1]]);
            }
        }
        let e = dispatch([64, 64], [32, 16], Widths).unwrap_err().to_string();
        assert_eq!(e, "key `policy.hidden` = [32, 16] is not a compiled size");
        let e = dispatch([63, 64], [32, 32], Widths).unwrap_err().to_string();
        assert_eq!(e, "key `dynamics.hidden` = [63, 64] is not a compiled size");
    }
}
