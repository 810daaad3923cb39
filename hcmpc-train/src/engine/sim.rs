//! The compiled model and one simulation of it.

use super::EngineError;
use mujoco_rs::mujoco_c::{mj_version, mjVERSION_HEADER};
use mujoco_rs::prelude::{MjData, MjModel, MjtWarning};
use std::path::Path;
use std::sync::{Arc, Once};

/// The MuJoCo version the binding is generated for, as `mj_version()` reports it (3.17.0).
pub const MUJOCO_VERSION: u32 = mjVERSION_HEADER;

/// The warnings with which MuJoCo signals a diverged state (after which it resets the data),
/// and what each is about.
const DIVERGED: [(MjtWarning, &str); 3] = [
    (MjtWarning::mjWARN_BADQPOS, "qpos"),
    (MjtWarning::mjWARN_BADQVEL, "qvel"),
    (MjtWarning::mjWARN_BADQACC, "qacc"),
];

/// Before the first call into MuJoCo: its library must be the binding's version (the binding
/// would panic otherwise), and its messages go to the `log` crate rather than to stdout and a
/// `MUJOCO_LOG.TXT` in the working directory; the ones that matter come back as errors.
fn init() -> Result<(), EngineError> {
    static HOOK: Once = Once::new();
    // SAFETY: `mj_version` only returns a constant of the loaded library.
    let linked = unsafe { mj_version() } as u32;
    if linked != mjVERSION_HEADER {
        return Err(EngineError::Version { linked, expected: mjVERSION_HEADER });
    }
    // SAFETY: the hook is installed once, before this module makes any other MuJoCo call; the
    // `Once` holds every other thread back until it is in place.
    HOOK.call_once(|| unsafe { mujoco_rs::logging::install_logging_hook() });
    Ok(())
}

/// A compiled MJCF model. Cheap to clone (shared); any number of [`MujocoSim`]s run on it.
#[derive(Clone, Debug)]
pub struct MujocoModel {
    model: Arc<MjModel>,
    source: String,
}

impl MujocoModel {
    /// Compiles the MJCF file at `path` (its includes and assets relative to it).
    pub fn from_xml_file(path: impl AsRef<Path>) -> Result<Self, EngineError> {
        let path = path.as_ref();
        let source = path.display().to_string();
        let load_error = |message: String| EngineError::Load { source: source.clone(), message };
        // The binding panics on a path it cannot hand to C; refuse it here instead.
        let text = path.to_str().ok_or_else(|| load_error("the path is not UTF-8".into()))?;
        if text.contains('\0') {
            return Err(load_error("the path contains a NUL byte".into()));
        }
        init()?;
        let model = MjModel::from_xml(path).map_err(|e| load_error(load_message(e)))?;
        Ok(Self { model: Arc::new(model), source })
    }

    /// Compiles an MJCF model given as text (no file includes or assets).
    pub fn from_xml_str(xml: &str) -> Result<Self, EngineError> {
        let source = "<string>".to_string();
        init()?;
        let model = MjModel::from_xml_string(xml)
            .map_err(|e| EngineError::Load { source: source.clone(), message: load_message(e) })?;
        Ok(Self { model: Arc::new(model), source })
    }

    /// Where the model came from: its file, or `<string>`.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Number of generalized coordinates (the length of `qpos`).
    pub fn nq(&self) -> usize {
        self.model.ffi().nq as usize
    }

    /// Number of degrees of freedom (the length of `qvel`).
    pub fn nv(&self) -> usize {
        self.model.ffi().nv as usize
    }

    /// Number of actuators (the length of `ctrl`).
    pub fn nu(&self) -> usize {
        self.model.ffi().nu as usize
    }

    /// The integrator step, s.
    pub fn timestep(&self) -> f64 {
        self.model.ffi().opt.timestep
    }

    /// Number of bodies, the world (body 0) included.
    pub fn nbody(&self) -> usize {
        self.model.ffi().nbody as usize
    }

    /// The compiled inertial properties of body `i` (0 is the world); `None` past the last.
    pub fn body_inertial(&self, i: usize) -> Option<Inertial> {
        Some(Inertial {
            mass: *self.model.body_mass().get(i)?,
            com: *self.model.body_ipos().get(i)?,
            inertia: *self.model.body_inertia().get(i)?,
            frame: *self.model.body_iquat().get(i)?,
        })
    }

    /// Each degree of freedom's damping, N·s/m or N·m·s/rad.
    pub fn dof_damping(&self) -> &[f64] {
        self.model.dof_damping()
    }

    /// Each degree of freedom's armature, kg or kg·m².
    pub fn dof_armature(&self) -> &[f64] {
        self.model.dof_armature()
    }

    /// The gear (first transmission component) of actuator `i`; `None` past the last.
    pub fn actuator_gear(&self, i: usize) -> Option<f64> {
        self.model.actuator_gear().get(i).map(|g| g[0])
    }

    /// Gravity, m/s².
    pub fn gravity(&self) -> [f64; 3] {
        self.model.ffi().opt.gravity
    }
}

/// A body's compiled inertial properties (MuJoCo's `body_mass`, `body_ipos`, `body_inertia`,
/// `body_iquat`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body's frame, m.
    pub com: [f64; 3],
    /// Principal moments of inertia about the centre of mass, kg·m².
    pub inertia: [f64; 3],
    /// Orientation of the principal axes in the body's frame (w, x, y, z).
    pub frame: [f64; 4],
}

fn load_message(e: mujoco_rs::error::MjModelError) -> String {
    match e {
        mujoco_rs::error::MjModelError::LoadFailed(m) => m,
        other => other.to_string(),
    }
}

/// One simulation (MuJoCo's `mjData`) of a [`MujocoModel`].
#[derive(Debug)]
pub struct MujocoSim {
    data: MjData<Arc<MjModel>>,
    nq: usize,
    nv: usize,
    nu: usize,
}

impl MujocoSim {
    /// A simulation of `model` in its initial state (`qpos0`, at rest, time 0).
    pub fn new(model: &MujocoModel) -> Result<Self, EngineError> {
        let data = MjData::try_new(model.model.clone()).map_err(|_| EngineError::Alloc)?;
        Ok(Self { data, nq: model.nq(), nv: model.nv(), nu: model.nu() })
    }

    /// Number of generalized coordinates.
    pub fn nq(&self) -> usize {
        self.nq
    }

    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.nv
    }

    /// Number of actuators.
    pub fn nu(&self) -> usize {
        self.nu
    }

    /// Resets everything (`mj_resetData`: time, controls, the solver's warm start) and sets the
    /// state. On an error the simulation is left as it was.
    pub fn reset(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EngineError> {
        check("qpos", qpos, self.nq)?;
        check("qvel", qvel, self.nv)?;
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        Ok(())
    }

    /// Holds `ctrl` for `frame_skip` integrator steps (`mj_step`). MuJoCo clamps `ctrl` to the
    /// actuators' `ctrlrange`. A wrong length, a non-finite control or a zero frame skip is
    /// refused before anything runs; a diverged state is [`EngineError::Unstable`].
    pub fn step(&mut self, ctrl: &[f64], frame_skip: usize) -> Result<(), EngineError> {
        check("ctrl", ctrl, self.nu)?;
        if frame_skip == 0 {
            return Err(EngineError::FrameSkip);
        }
        self.data.ctrl_mut().copy_from_slice(ctrl);
        for substep in 0..frame_skip {
            for (w, _) in DIVERGED {
                self.data.warning_mut()[w as usize].number = 0;
            }
            self.data.step();
            if let Some((_, what)) =
                DIVERGED.iter().find(|(w, _)| self.data.warning()[*w as usize].number > 0)
            {
                return Err(EngineError::Unstable { substep, what });
            }
            // MuJoCo checks the state at the start of a step; a step can still end non-finite.
            if !self.data.qpos().iter().all(|x| x.is_finite()) {
                return Err(EngineError::Unstable { substep, what: "qpos" });
            }
            if !self.data.qvel().iter().all(|x| x.is_finite()) {
                return Err(EngineError::Unstable { substep, what: "qvel" });
            }
        }
        Ok(())
    }

    /// The generalized coordinates (`nq`).
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// The generalized velocities (`nv`).
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// Simulated time since the last reset, s.
    pub fn time(&self) -> f64 {
        self.data.ffi().time
    }
}

/// `values` has the model's `len` entries, all finite.
fn check(field: &'static str, values: &[f64], len: usize) -> Result<(), EngineError> {
    if values.len() != len {
        return Err(EngineError::Length { field, expected: len, got: values.len() });
    }
    match values.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(EngineError::NonFinite { field, index }),
        None => Ok(()),
    }
}
