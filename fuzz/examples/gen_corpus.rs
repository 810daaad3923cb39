//! Writes the committed seed corpus: `cargo run --release --example gen_corpus [TARGET…]` in
//! `fuzz/` (replaces the `seed-*` files of the named targets, default all).
//!
//! Random byte strings from a fixed seed are decoded as each target's input; the first input of
//! every distinct "signature" (which variants and outcomes it exercises) is kept, up to a few
//! dozen per target. The blob corpus also gets every base blob, valid, as `Raw` bytes.

use std::collections::BTreeMap;
use std::path::Path;

use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::safety::{SafetyFilter, SweepConfig};
use hcmpc_fuzz::{blob, decode, filter, planner, qblob, scene};

fn filter_signature(data: &[u8]) -> Option<String> {
    let x: filter::FilterInput = decode(data)?;
    let i = x.decode();
    let g = ArmGeometry::new(i.geometry[0], i.geometry[1], i.geometry[2]).ok();
    let obs: Vec<_> =
        i.obstacles.iter().filter_map(|(c, r)| hcmpc_core::arm::Obstacle::new(*c, *r).ok()).collect();
    let verdict = g.and_then(|g| {
        let f = SafetyFilter::new(
            g,
            &obs,
            i.layer().ok()?,
            SweepConfig { tolerance: i.tolerance, max_checks: i.max_checks, second_order: i.second_order },
        )
        .ok()?;
        Some(f.check(&i.start, &i.states))
    });
    let plant_verdict = g.zip(i.plant).and_then(|(g, (p, gain))| {
        let f = SafetyFilter::new(
            g,
            &obs,
            i.layer().ok()?,
            SweepConfig { tolerance: i.tolerance, max_checks: i.max_checks, second_order: i.second_order },
        )
        .ok()?
        .with_plant(filter::make_plant(&p).ok()?, gain)
        .ok()?;
        Some(f.check(&i.start, &i.states).safe)
    });
    let touch = x.obstacles.iter().any(|o| matches!(o, filter::ObstacleIn::Touch { .. }));
    let large = x.steps.iter().any(|s| matches!(s, filter::StepIn::Large(_) | filter::StepIn::Curved(_)));
    let big_angles = x.offset.iter().any(Option::is_some);
    Some(format!(
        "{}-{}-{}-{}-{}-{}-{}-{}-{}-{}",
        verdict.map_or("refused".into(), |v| format!("{}{}", v.safe, v.sweep_checks > 0)),
        plant_verdict.map_or("none".into(), |v| format!("plant{v}")),
        obs.len().min(2),
        i.states.len().min(3),
        touch,
        large,
        big_angles,
        !x.nonfinite.is_empty() || !x.wild.is_empty(),
        x.start_v.is_some(),
        !i.schedule.is_empty()
    ))
}

fn blob_signature(data: &[u8]) -> Option<String> {
    let x: blob::BlobInput = decode(data)?;
    let kind = match &x {
        blob::BlobInput::Raw(_) => "raw".to_string(),
        blob::BlobInput::Prefixed(_) => "prefixed".to_string(),
        blob::BlobInput::Mutate { base, resize, fix_header_crc, fix_payload_crc, edits, .. } => format!(
            "mutate{}-{}-{fix_header_crc}-{fix_payload_crc}-{}",
            base % 4,
            match resize {
                blob::Resize::Keep => 0,
                blob::Resize::Truncate(_) => 1,
                blob::Resize::Extend(_) => 2,
                blob::Resize::Values(_) => 3,
            },
            edits.len().min(2)
        ),
        blob::BlobInput::Encode { base, faults, .. } => format!("encode{}-{}", base % 4, faults.len().min(2)),
    };
    Some(kind)
}

fn qblob_signature(data: &[u8]) -> Option<String> {
    let x: qblob::QBlobInput = decode(data)?;
    Some(match &x {
        qblob::QBlobInput::Raw(_) => "raw".to_string(),
        qblob::QBlobInput::Prefixed(_) => "prefixed".to_string(),
        qblob::QBlobInput::Mutate { edits, cut, fix_crcs, foreign, .. } => {
            format!("mutate-{}-{}-{fix_crcs}-{foreign}", edits.len().min(2), cut.is_some())
        }
    })
}

fn planner_signature(data: &[u8]) -> Option<String> {
    let x: planner::PlannerInput = decode(data)?;
    let model = match x.model {
        planner::ModelIn::Toy { .. } => 0,
        planner::ModelIn::Random { .. } => 1,
        planner::ModelIn::Hostile { .. } => 2,
    };
    let steps = x.ops.iter().filter(|o| matches!(o, planner::Op::Step)).count().min(2);
    let shoot = x.ops.iter().any(|o| matches!(o, planner::Op::Shoot(_)));
    let ensemble = x.ops.iter().any(|o| matches!(o, planner::Op::Ensemble { n, .. } if n % 3 > 0));
    let supervise = x.ops.iter().position(|o| matches!(o, planner::Op::Supervise(_)));
    // Deployed loops are the most valuable seeds: sign them by where they come and by
    // whether the loop gets to a certified step.
    let sup = supervise.map(|p| {
        let before = planner::STATS[6].load(std::sync::atomic::Ordering::Relaxed);
        planner::run(&x);
        let after = planner::STATS[6].load(std::sync::atomic::Ordering::Relaxed);
        format!("sup{}{}", p.min(1), after > before)
    });
    let plant = x.ops.iter().any(|o| matches!(o, planner::Op::SetPlant(Some(_))));
    let big = x.ops.iter().any(|o| matches!(o, planner::Op::SetStateLarge(..)));
    Some(format!(
        "{model}-{}-{}-{steps}-{shoot}-{ensemble}-{}-{}-{plant}-{big}",
        x.small_ws,
        x.lazy,
        x.obstacles.len().min(2),
        sup.unwrap_or_default()
    ))
}

fn scene_signature(data: &[u8]) -> Option<String> {
    let x: scene::SceneInput = decode(data)?;
    let i = x.decode();
    let n = i.n;
    let chain = hcmpc_fuzz::scene::chain_accepted(&i);
    let kind = |s: &scene::ShapeIn| match s {
        scene::ShapeIn::Disc { .. } => 0,
        scene::ShapeIn::Capsule { .. } => 1,
        scene::ShapeIn::HalfPlane { .. } => 2,
        scene::ShapeIn::TouchDisc { .. }
        | scene::ShapeIn::TouchCapsule { .. }
        | scene::ShapeIn::TouchPlane { .. } => 3,
        scene::ShapeIn::Raw { .. } => 4,
    };
    let kinds = x.shapes.iter().take(scene::MAX_INPUT_SHAPES).fold(0u8, |m, s| m | 1 << kind(s));
    let count = match x.shapes.len().min(scene::MAX_INPUT_SHAPES) {
        0 => 0,
        1..=8 => 1,
        _ => 2,
    };
    let finite = i.q[..n].iter().all(|v| v.is_finite());
    let big = x.offset.iter().any(Option::is_some);
    Some(format!(
        "n{n}-{chain}-{count}-k{kinds:02x}-{finite}-{big}-{}-{}-{}",
        x.ranges.is_some(),
        x.equal_radii && n == 2,
        !x.wild.is_empty()
    ))
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    // Targets named on the command line (default: all); each has its own random stream, so
    // regenerating one never changes another's seeds.
    let only: Vec<String> = std::env::args().skip(1).collect();
    type Sig = fn(&[u8]) -> Option<String>;
    let targets: [(&str, Sig, usize, usize); 5] = [
        ("safety_filter", filter_signature, 60, 300),
        ("blob", blob_signature, 30, 400),
        ("planner_step", planner_signature, 50, 400),
        ("qblob", qblob_signature, 20, 200),
        ("scene", scene_signature, 60, 300),
    ];
    for (name, sig, keep, max_len) in targets {
        if !only.is_empty() && !only.iter().any(|t| t == name) {
            continue;
        }
        let mut x = name
            .bytes()
            .fold(0x2545_F491_4F6C_DD1Du64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01B3));
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let dir = root.join(name);
        // Only the generated seeds are replaced (harvested ones, `harvest-*`, stay).
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with("seed-") {
                    std::fs::remove_file(e.path()).unwrap();
                }
            }
        }
        std::fs::create_dir_all(&dir).unwrap();
        let mut kept: BTreeMap<String, Vec<u8>> = BTreeMap::new();
        for _ in 0..200_000 {
            if kept.len() >= keep {
                break;
            }
            let len = 8 + (next() as usize % max_len);
            let data: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if let Some(s) = sig(&data) {
                kept.entry(s).or_insert(data);
            }
        }
        if name == "blob" {
            // Each valid base blob as `Raw` bytes (arbitrary 1.5 takes a `Vec<u8>` rest as
            // (continue, byte) pairs), and each base unmodified as a `Mutate` input.
            for base in 0..4u8 {
                let valid = blob::valid_blob(base, 7 + u64::from(base));
                let mut d = vec![0u8, 0, 0, 0];
                valid.iter().for_each(|b| d.extend_from_slice(&[1, *b]));
                match decode::<blob::BlobInput>(&d) {
                    Some(blob::BlobInput::Raw(b)) if b == valid => {
                        kept.insert(format!("valid{base}"), d);
                    }
                    other => panic!("Raw encoding changed: {:?}", other.map(|_| ())),
                }
                for _ in 0..2_000_000 {
                    let len = 8 + (next() as usize % 40);
                    let data: Vec<u8> = (0..len).map(|_| next() as u8).collect();
                    if let Some(blob::BlobInput::Mutate {
                        base: b, edits, resize: blob::Resize::Keep, ..
                    }) = decode::<blob::BlobInput>(&data)
                        && b % 4 == base
                        && edits.is_empty()
                    {
                        kept.insert(format!("unmodified{base}"), data);
                        break;
                    }
                }
            }
        }
        for (i, (s, data)) in kept.iter().enumerate() {
            hcmpc_fuzz::run_target(name, data);
            let file = dir.join(format!("seed-{i:02}-{}", s.replace(['/', ' '], "_")));
            std::fs::write(file, data).unwrap();
        }
        println!("{name}: {} seeds", kept.len());
    }
}
