//! The smallest control loop: the trained controller's blob from flash, checked once, one
//! supervisor of the shipped preset, then 200 periods with the learned model as the plant.
//! The same file runs on a Cortex-M7 (under QEMU) and on the host; both print the same line.
#![cfg_attr(target_os = "none", no_std, no_main)]

use core::ptr::addr_of_mut;
use hcmpc_core::prelude::*;

// Fixed storage, no heap: the controller and the workspace of K = 128 candidates over H = 10.
static mut CONTROLLER: EmbeddedController = EmbeddedController::ZERO;
static mut WORKSPACE: Rollouts<128, 10> = Rollouts::ZERO;

/// A checksum of the decided actions, and how many steps were certified.
fn run() -> Result<(u64, u32), Error> {
    // SAFETY: the only references to the statics, taken once.
    let (controller, ws) = unsafe { (&mut *addr_of_mut!(CONTROLLER), &mut *addr_of_mut!(WORKSPACE)) };
    // The blob must be of the arm this firmware drives: one of another arm is refused.
    BlobView::new_checked(&hcmpc_firmware_controller::BLOB)?
        .load_into_for(controller, &ArmGeometry::REACHER)?;
    let mut supervisor = Supervisor::<10>::new(SHIPPED.config, controller, 1)?;
    let obstacles = [Obstacle::new([0.1, 0.1], 0.02)?];
    let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
    let mut state = ArmState::from_array([-1.0, 0.5, 0.0, 0.0]);
    let (mut hash, mut certified) = (0xcbf2_9ce4_8422_2325u64, 0);
    for _ in 0..200 {
        // A refused measurement (a sensor fault) gets the brake, never an unchecked action.
        let action = match supervisor.step(controller, &state, &task, ws) {
            Ok(decided) => {
                certified +=
                    matches!(decided.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. }) as u32;
                decided.action
            }
            Err(_) => brake(&state, SHIPPED.config.sampler.brake_gain, &controller.bounds),
        };
        for a in action {
            hash = (hash ^ u64::from(a.to_bits())).wrapping_mul(0x0100_0000_01b3); // FNV-1a
        }
        // A robot applies `action` to its motors and measures the next state (when the action
        // lands a period late, it plans from `actuation_state`).
        state = controller.dynamics.predict(&state, &action);
    }
    Ok((hash, certified))
}

#[cfg(target_os = "none")]
#[cortex_m_rt::entry]
fn main() -> ! {
    use cortex_m_semihosting::{debug, hprintln};
    let r = run();
    match &r {
        Ok((hash, n)) => hprintln!("minimal: checksum {:#018x}, {} of 200 steps certified", hash, n),
        Err(e) => hprintln!("minimal: refused: {}", e),
    }
    debug::exit(if r.is_ok() { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {}
}

#[cfg(target_os = "none")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {}
}

#[cfg(not(target_os = "none"))]
fn main() -> Result<(), Error> {
    let (hash, n) = run()?;
    println!("minimal: checksum {hash:#018x}, {n} of 200 steps certified");
    Ok(())
}
