//! Export of the trained controller into the core: the weight blob
//! (`hcmpc_core::blob::write`, `docs/blob-format.md`) and Rust source that defines the
//! controller as a `static`, built at compile time by the core's `const` checked constructors,
//! for firmware that keeps its weights in flash; and the pipeline's export stage, which writes
//! both into a run directory and verifies the blob ([`write_run`]). Beside the final
//! controller's blob, f_θ* in int16 fixed point ([`quantized`], [`quantized_blob`]): the
//! int16 variant of the blob (`hcmpc_core::blob::quantized`).
//!
//! Floats in the source are Rust's shortest round-trip form (`{:e}`, then `_f32`): the
//! compiler parses each back to the same bits (tested), so the embedded network is the
//! trained one bit for bit.

use crate::config::Config;
use crate::run::{Ctx, RunDir, write_atomic};
use crate::shapes::OBS;
use anyhow::{anyhow, bail};
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::mlp::{Activation, Dense, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::policy::{ActionBounds, GaussianPolicy};
use hcmpc_core::qdynamics::QuantizedDynamics;
use std::fmt::Write as _;

/// f_θ with its network in int16 fixed point, quantized on the state-action pairs of
/// D_RAND's training trajectories (the data its normalizers were fitted on; the quantizer
/// leaves twice their range of headroom), so that the held-out ones measure its error
/// (`metrics/model_error_i16.csv`). Deterministic: the same run gives the same bits.
pub fn quantized<const H1: usize, const H2: usize>(
    dynamics: &LearnedDynamics<H1, H2>,
    d_rand: &[crate::learn::data::Traj],
) -> anyhow::Result<Box<QuantizedDynamics<H1, H2>>> {
    let calibration: Vec<[f32; hcmpc_core::dynamics::FEATURES]> = d_rand
        .iter()
        .filter(|t| !t.val)
        .flat_map(|t| {
            t.states.iter().zip(&t.actions).map(|(s, a)| {
                QuantizedDynamics::calibration_input(dynamics, &hcmpc_core::arm::ArmState::from_array(*s), a)
            })
        })
        .collect();
    let q = QuantizedDynamics::quantize(dynamics, &calibration)
        .map_err(|e| anyhow!("f_θ cannot be quantized to int16: {e}"))?;
    Ok(Box::new(q))
}

/// The int16 dynamics blob of `q`, for the f32 blob `base` it was quantized from; checked to
/// load back against it, bit for bit.
pub fn quantized_blob<const H1: usize, const H2: usize>(
    q: &QuantizedDynamics<H1, H2>,
    base: &[u8],
) -> anyhow::Result<Vec<u8>> {
    use hcmpc_core::blob::quantized::{QuantizedView, encoded_len, write};
    let base = BlobView::new_checked(base).map_err(|e| anyhow!("f32 blob refused: {e}"))?;
    let mut out = vec![0u8; encoded_len::<H1, H2>()];
    let n = write(q, base.payload_crc(), &mut out).map_err(|e| anyhow!("int16 blob refused: {e}"))?;
    out.truncate(n);
    let mut back = hcmpc_core::zeroable::boxed::<QuantizedDynamics<H1, H2>>();
    QuantizedView::new_checked(&out)
        .and_then(|v| v.load_into(&base, &mut back))
        .map_err(|e| anyhow!("exported int16 blob does not load: {e}"))?;
    if *back != *q {
        bail!("exported int16 blob does not reproduce the quantized network");
    }
    Ok(out)
}

/// Assembles the controller: f_θ*, π_φ, the deployment Σ of the configuration
/// (`policy.deploy_std`: the default the deployed mode samples with), the nominal arm's
/// geometry and dt.
pub fn controller<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    dynamics: &LearnedDynamics<H1, H2>,
    policy: &GaussianPolicy<O, P1, P2>,
) -> anyhow::Result<Box<Controller<O, H1, H2, P1, P2>>> {
    let task = crate::deploy::episodes::task_config(cfg);
    let mut c = crate::learn::nn::boxed_zeroed::<Controller<O, H1, H2, P1, P2>>();
    c.dynamics.clone_from(dynamics);
    c.policy.clone_from(policy);
    c.policy_std = cfg.policy.deploy_std.map(|s| s as f32);
    c.geometry = crate::bridge::controller_geometry(&task);
    c.bounds = ActionBounds::UNIT;
    c.dt = task.arm.env_dt() as f32;
    c.check().map_err(|e| anyhow::anyhow!("the trained controller is not valid: {e:?}"))?;
    Ok(c)
}

/// The blob bytes.
pub fn blob<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &Controller<O, H1, H2, P1, P2>,
) -> anyhow::Result<Vec<u8>> {
    let mut out = vec![0u8; hcmpc_core::blob::encoded_len::<O, H1, H2, P1, P2>()];
    let n = hcmpc_core::blob::write(c, &mut out).map_err(|e| anyhow::anyhow!("blob refused: {e:?}"))?;
    out.truncate(n);
    Ok(out)
}

/// A float literal that parses back to exactly `v` (finite values only: the core refuses
/// non-finite weights before export).
pub fn float(v: f32) -> String {
    let s = format!("{v:e}");
    debug_assert_eq!(s.parse::<f32>().map(f32::to_bits), Ok(v.to_bits()));
    format!("{s}_f32")
}

fn floats(out: &mut String, v: &[f32], indent: &str) {
    out.push('[');
    for (i, x) in v.iter().enumerate() {
        if i % 8 == 0 {
            out.push('\n');
            out.push_str(indent);
            out.push_str("    ");
        } else {
            out.push(' ');
        }
        out.push_str(&float(*x));
        out.push(',');
    }
    out.push('\n');
    out.push_str(indent);
    out.push(']');
}

fn activation(a: Activation) -> &'static str {
    match a {
        Activation::Identity => "Activation::Identity",
        Activation::Relu => "Activation::Relu",
        Activation::Tanh => "Activation::Tanh",
    }
}

fn dense<const I: usize, const O: usize>(out: &mut String, d: &Dense<I, O>) {
    out.push_str("Dense {\n        weight: [");
    for row in &d.weight {
        out.push_str("\n            ");
        floats(out, row, "            ");
        out.push(',');
    }
    out.push_str("\n        ],\n        bias: ");
    floats(out, &d.bias, "        ");
    out.push_str(",\n    }");
}

fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    out: &mut String,
    name: &str,
    doc: &str,
    m: &Mlp<I, H1, H2, O>,
) {
    let _ = writeln!(out, "/// {doc}");
    let _ = write!(out, "pub const {name}: Mlp<{I}, {H1}, {H2}, {O}> = Mlp {{\n    l1: ");
    dense(out, &m.l1);
    out.push_str(",\n    l2: ");
    dense(out, &m.l2);
    out.push_str(",\n    l3: ");
    dense(out, &m.l3);
    let _ = writeln!(
        out,
        ",\n    hidden: {},\n    output: {},\n}};\n",
        activation(m.hidden),
        activation(m.output)
    );
}

fn array(out: &mut String, name: &str, doc: &str, v: &[f32]) {
    let _ = writeln!(out, "/// {doc}");
    let _ = write!(out, "pub const {name}: [f32; {}] = ", v.len());
    floats(out, v, "");
    out.push_str(";\n\n");
}

fn normalizer<const N: usize>(out: &mut String, prefix: &str, what: &str, n: &Normalizer<N>) {
    array(out, &format!("{prefix}_MEAN"), &format!("μ of {what}."), n.mean());
    array(out, &format!("{prefix}_STD"), &format!("σ of {what}."), n.std());
    let _ = writeln!(out, "/// ε of {what}.\npub const {prefix}_EPS: f32 = {};\n", float(n.eps()));
}

/// `Normalizer::new(PREFIX_MEAN, PREFIX_STD, PREFIX_EPS)` in const context: a refusal stops
/// the build.
fn normalizer_expr(prefix: &str, indent: &str) -> String {
    format!(
        "match Normalizer::new({prefix}_MEAN, {prefix}_STD, {prefix}_EPS) {{\n\
         {indent}    Ok(n) => n,\n\
         {indent}    Err(_) => panic!(\"{prefix}: refused by Normalizer::new\"),\n\
         {indent}}}"
    )
}

/// Rust source of the controller: `pub static CONTROLLER`, a const expression over the
/// networks (the core's public `Mlp`/`Dense` fields), the normalizer statistics through
/// `Normalizer::new`, the geometry and actuator range through their checked constructors (all
/// `const fn`), and the contract constants. The compiler evaluates the constructors; one that
/// refuses its values is a compile error, never a run-time panic. What no constructor checks
/// (finite weights, the observation size, Σ) is `CONTROLLER.check()`, for the user to call.
pub fn rust_source<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &Controller<O, H1, H2, P1, P2>,
    provenance: &str,
) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "// @generated by `hcmpc-train export` ({provenance}). Do not edit: re-export instead.\n\
         //\n\
         // The trained HCMPC controller as a `static` built at compile time, for firmware that keeps\n\
         // its weights in flash. Floats are exact (shortest round-trip form). Save it as `weights.rs`\n\
         // beside the crate root, declare `mod weights;` and use `weights::CONTROLLER` (check it once\n\
         // at start-up with `weights::CONTROLLER.check()`: finite weights, observation size, Σ).\n\
         //\n\
         // The core's checked constructors are `const fn`s, so the compiler runs their checks here:\n\
         // the `panic!`s below are evaluated by the compiler while it builds the static (a refused\n\
         // value is a compile error) and never exist in the program. (A trained weight may land\n\
         // within clippy's reach of a named constant such as log10(2): it is a weight, not one.)\n\
         #![allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal)]\n\n\
         use hcmpc_core::arm::ArmGeometry;\n\
         use hcmpc_core::controller::Controller;\n\
         use hcmpc_core::dynamics::LearnedDynamics;\n\
         use hcmpc_core::mlp::{{Activation, Dense, Mlp}};\n\
         use hcmpc_core::norm::Normalizer;\n\
         use hcmpc_core::policy::{{ActionBounds, GaussianPolicy, ObservationKind}};\n\n\
         /// The controller type of these weights.\n\
         pub type ExportedController = Controller<{O}, {H1}, {H2}, {P1}, {P2}>;\n\n"
    );
    mlp(&mut s, "DYNAMICS_NET", "f_θ: features → normalized state delta.", &c.dynamics.net);
    normalizer(&mut s, "DYNAMICS_INPUT", "the dynamics input features", &c.dynamics.input);
    normalizer(&mut s, "DYNAMICS_DELTA", "the state deltas", &c.dynamics.delta);
    mlp(&mut s, "POLICY_MEAN", "μ_φ: normalized observation → action mean.", &c.policy.mean);
    normalizer(&mut s, "POLICY_OBS", "the policy observation", &c.policy.obs_norm);
    let obs = match c.policy.obs {
        hcmpc_core::policy::ObservationKind::Reacher10 => "Reacher10",
        hcmpc_core::policy::ObservationKind::Reacher13 => "Reacher13",
    };
    let g: ArmGeometry = c.geometry;
    let _ = write!(
        s,
        "/// Observation layout of the policy.\npub const OBSERVATION: ObservationKind = ObservationKind::{obs};\n\
         /// Σ's standard deviations.\npub const POLICY_STD: [f32; 2] = [{}, {}];\n\
         /// Link lengths and capsule radius, m.\npub const GEOMETRY: [f32; 3] = [{}, {}, {}];\n\
         /// Actuator range (low, high).\npub const BOUNDS: [[f32; 2]; 2] = [[{}, {}], [{}, {}]];\n\
         /// Control period of one model step, s.\npub const DT: f32 = {};\n\n",
        float(c.policy_std[0]),
        float(c.policy_std[1]),
        float(g.l1()),
        float(g.l2()),
        float(g.radius()),
        float(c.bounds.low()[0]),
        float(c.bounds.low()[1]),
        float(c.bounds.high()[0]),
        float(c.bounds.high()[1]),
        float(c.dt),
    );
    let _ = write!(
        s,
        "/// The trained controller, in flash: no RAM copy, nothing to load.\n\
         pub static CONTROLLER: ExportedController = Controller {{\n\
         \x20   dynamics: LearnedDynamics {{\n\
         \x20       net: DYNAMICS_NET,\n\
         \x20       input: {},\n\
         \x20       delta: {},\n\
         \x20   }},\n\
         \x20   policy: GaussianPolicy {{\n\
         \x20       mean: POLICY_MEAN,\n\
         \x20       obs_norm: {},\n\
         \x20       obs: OBSERVATION,\n\
         \x20   }},\n\
         \x20   policy_std: POLICY_STD,\n\
         \x20   geometry: match ArmGeometry::new(GEOMETRY[0], GEOMETRY[1], GEOMETRY[2]) {{\n\
         \x20       Ok(g) => g,\n\
         \x20       Err(_) => panic!(\"GEOMETRY: refused by ArmGeometry::new\"),\n\
         \x20   }},\n\
         \x20   bounds: match ActionBounds::new(BOUNDS[0], BOUNDS[1]) {{\n\
         \x20       Ok(b) => b,\n\
         \x20       Err(_) => panic!(\"BOUNDS: refused by ActionBounds::new\"),\n\
         \x20   }},\n\
         \x20   // What the blob reader refuses: a control period that is not finite and positive.\n\
         \x20   dt: if DT.is_finite() && DT > 0.0 {{ DT }} else {{ panic!(\"DT: not finite and positive\") }},\n\
         }};\n",
        normalizer_expr("DYNAMICS_INPUT", "        "),
        normalizer_expr("DYNAMICS_DELTA", "        "),
        normalizer_expr("POLICY_OBS", "        "),
    );
    s
}

// ---------------------------------------------------------------------------------------------
// The export stage on a run directory.

/// What the export wrote (for the report).
#[derive(Clone, Debug)]
pub struct ExportInfo {
    /// Bytes of `export/controller.blob`.
    pub blob_len: usize,
    /// CRC-32 of the blob's payload.
    pub payload_crc: u32,
    /// The controller's Rust type, as the generated source names it.
    pub controller_type: String,
}

fn controller_type<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>()
-> String {
    format!("Controller<{O}, {H1}, {H2}, {P1}, {P2}>")
}

/// The export stage: stage 2's controller (f_θ*, π_φ*) as `export/controller.blob` and
/// `export/controller.rs`, after checking that the blob loads through the firmware's path (the
/// checked view) into the same controller.
pub fn write_run<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    model: &LearnedDynamics<H1, H2>,
    policy: &GaussianPolicy<OBS, P1, P2>,
) -> anyhow::Result<(Box<Controller<OBS, H1, H2, P1, P2>>, ExportInfo)> {
    let cfg = ctx.cfg;
    let c = controller::<OBS, H1, H2, P1, P2>(cfg, model, policy)?;
    let bytes = blob(&c)?;
    let view =
        BlobView::new_checked(&bytes).map_err(|e| anyhow!("exported blob refused by the core: {e:?}"))?;
    let mut back = crate::learn::nn::boxed_zeroed::<Controller<OBS, H1, H2, P1, P2>>();
    *back = Controller::ZERO;
    view.load_into(&mut back).map_err(|e| anyhow!("exported blob does not load: {e:?}"))?;
    if *back != *c {
        bail!("exported blob does not reproduce the controller");
    }
    let ty = controller_type::<OBS, H1, H2, P1, P2>();
    let provenance = format!("profile {}, seed {}", cfg.profile.name(), cfg.seed);
    write_atomic(&ctx.dir.path("export/controller.blob"), &bytes)?;
    write_atomic(&ctx.dir.path("export/controller.rs"), rust_source(&c, &provenance).as_bytes())?;
    ctx.say(&format!(
        "export: {ty}, {} bytes -> {}/export/controller.blob, controller.rs",
        bytes.len(),
        ctx.dir.root.display()
    ));
    let info = ExportInfo { blob_len: bytes.len(), payload_crc: view.payload_crc(), controller_type: ty };
    Ok((c, info))
}

/// What an earlier export stage left in `dir`, if its blob passes the checked view.
pub fn existing_info<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    dir: &RunDir,
) -> anyhow::Result<Option<ExportInfo>> {
    let p = dir.path("export/controller.blob");
    if !p.exists() {
        return Ok(None);
    }
    let bytes = dir.read(&p)?;
    Ok(BlobView::new_checked(&bytes).ok().map(|v| ExportInfo {
        blob_len: bytes.len(),
        payload_crc: v.payload_crc(),
        controller_type: controller_type::<OBS, H1, H2, P1, P2>(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_literals_round_trip_exactly() {
        let mut r = hcmpc_core::rng::ControlRng::seed_from_u64(1);
        use hcmpc_core::rng::{Rng, SeedableRng};
        let specials =
            [0.0f32, -0.0, 1.0, -1.0, f32::MIN_POSITIVE, 1e-45, f32::MAX, f32::MIN, 0.1, 1.0 / 3.0];
        let randoms = (0..20_000).map(|_| f32::from_bits(r.next_u32())).filter(|v| v.is_finite());
        for v in specials.into_iter().chain(randoms) {
            let lit = float(v);
            let back: f32 = lit.trim_end_matches("_f32").parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{lit}");
        }
    }
}
