//! Scratch: run the Maze demonstration with noise and print where each skill ends.
use rand::SeedableRng;
use sim_mujoco::*;

fn main() {
    let cfg = SimParams {
        task_frame_site: Some("task".into()),
        ..SimParams::default()
    }
    .check()
    .unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/tasks/maze_floating.xml");
    let mut w = World::<FloatingEe>::from_xml_path(&path, &FloatingParams::default(), cfg).unwrap();
    let demo = [
        [0.0, 12.3, 0.0],
        [14.3, 13.0, 0.0],
        [15.0, 26.3, 0.0],
        [1.2, 27.0, 0.0],
        [0.0, 38.0, 0.0],
        [0.0, 48.0, 0.0],
    ];
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let mut ok = 0;
    let t = std::time::Instant::now();
    for ep in 0..n {
        w.reset();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ep as u64);
        let mut line = String::new();
        let mut time = 0.0;
        for g in demo {
            let o = w.execute(&Skill::to(g), &mut rng, 60.0 - time).unwrap();
            time += o.duration_s;
            let p = w.probe().unwrap();
            time += p.duration_s;
            let m = p.result.mode();
            line += &format!(
                " [{:5.1} {:5.1} {:4.1}|{:.1} {:.1} {:.1} {:?}]",
                o.state.position_cm[0],
                o.state.position_cm[1],
                o.state.position_cm[2],
                m[0],
                m[1],
                m[2],
                o.stop
            );
        }
        let s = w.state();
        let success = s.position_cm[1] > 41.0;
        ok += success as usize;
        println!(
            "{ep:3} {} t={time:.1}{line}",
            if success { "OK  " } else { "FAIL" }
        );
    }
    println!("success {ok}/{n} in {:.1}s", t.elapsed().as_secs_f64());
}
