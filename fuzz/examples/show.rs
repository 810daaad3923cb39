//! Prints what a fuzz input decodes to, then runs the target's properties on it:
//! `cargo run --release --example show TARGET FILE`.

use hcmpc_fuzz::{blob, decode, filter, planner, scene};

fn main() {
    let mut args = std::env::args().skip(1);
    let (target, file) = (args.next().expect("target"), args.next().expect("file"));
    let data = std::fs::read(&file).unwrap();
    match target.as_str() {
        "safety_filter" => {
            let x = decode::<filter::FilterInput>(&data);
            println!("{x:#?}");
            if let Some(x) = x {
                println!("{:#?}", x.decode());
            }
        }
        "blob" => println!("{:#?}", decode::<blob::BlobInput>(&data)),
        "planner_step" => println!("{:#?}", decode::<planner::PlannerInput>(&data)),
        "scene" => println!("{:#?}", decode::<scene::SceneInput>(&data)),
        t => panic!("unknown target {t}"),
    }
    hcmpc_fuzz::run_target(&target, &data);
    println!("all properties hold");
}
