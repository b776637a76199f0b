//! Scratch: calibrate the Drawer task (assets/tasks/drawer_floating.xml) on the floating
//! gripper. Runs the 6-skill demonstration N times with 1 cm action noise (episode `ep` seeded
//! with `ChaCha8Rng::seed_from_u64(ep)`), prints per-skill end states (gripper position, drawer
//! opening, handle angle), `o_m` and stop reasons, the failure modes with their frequencies,
//! `o_m` per contact state, how close the errors end to nominal states, a noise-free run and a
//! recovery check.
//!
//! `cargo run --release -p experiments --example drawer_scratch -- 200 [quiet]`
use rand::SeedableRng;
use sim_mujoco::*;

const OPEN: Option<GripperCommand> = Some(GripperCommand::Open);
const CLOSE: Option<GripperCommand> = Some(GripperCommand::Close);

/// The demonstration: palm goals in the task frame (cm) and gripper commands.
const DEMO: [([f64; 3], Option<GripperCommand>); 6] = [
    ([0.0, -7.0, 0.0], OPEN), // 1 pre-grasp: in front of the grip bar, gripper open
    ([0.0, -2.0, 0.0], None), // 2 reach: fingers around the bar
    ([0.0, -2.0, 0.0], CLOSE), // 3 grasp: close on the bar
    ([0.0, -1.3, -2.7], None), // 4 pull the handle down (latch released)
    ([0.0, -17.0, -2.7], None), // 5 pull the drawer open
    ([0.0, -20.0, -2.7], OPEN), // 6 release and back off
];
const NAMES: [&str; 6] = ["pregrasp", "reach", "grasp", "handle", "pull", "release"];
const LIMIT_S: f64 = 60.0;
/// Handle angle beyond which the latch tooth clears the catch, rad (from the geometry).
const CLEAR_RAD: f64 = 0.26;

/// Goal region G: the drawer more than 10 cm open.
fn in_goal(s: &Step) -> bool {
    s.o[0] > 10.0
}

struct Step {
    p: [f64; 3],
    /// Object coordinates: drawer opening (cm), handle angle (rad).
    o: [f64; 2],
    m: [f64; 3],
    stop: Stop,
    /// Index of the demonstration skill.
    k: usize,
    /// Finger opening relative to the bar's diameter, cm: about 0 holding the bar, -0.5
    /// closed on nothing, +5 open.
    grip: f64,
    /// How far the probe left the end-effector from where it started, cm.
    drift: f64,
    /// Distance from the end-effector to the controller's hold target when the skill ended
    /// (the preload the probe starts from), cm.
    lag: f64,
}

/// Contact state after a skill, from the finger opening, the object coordinates and the skill
/// (for the o_m table).
fn contact_state(s: &Step) -> &'static str {
    let holding = s.grip > -0.3 && s.grip < 1.0;
    if s.grip >= 1.0 {
        match s.k {
            0 => "free, open",
            1 => "open, bar between the fingers",
            _ => {
                if s.o[0] > 10.0 {
                    "released, drawer open"
                } else {
                    "released, drawer not open"
                }
            }
        }
    } else if !holding {
        if s.o[0] > 1.0 {
            "closed on nothing, drawer part/open"
        } else {
            "closed on nothing, drawer closed"
        }
    } else if s.o[0] > 1.0 {
        "holding the handle, drawer moving/open"
    } else if s.o[1] > CLEAR_RAD {
        "holding the handle down, latch free"
    } else if s.o[1] > 0.05 {
        "holding the handle part way, latched"
    } else {
        "holding the handle up, latched"
    }
}

fn classify(steps: &[Step]) -> &'static str {
    let Some(fin) = steps.last() else {
        return "other";
    };
    if in_goal(fin) {
        return "success";
    }
    let handle = steps
        .iter()
        .find(|s| s.k == 3)
        .map(|s| s.o[1])
        .unwrap_or(0.0);
    let max_open = steps.iter().map(|s| s.o[0]).fold(0.0, f64::max);
    if handle < 0.05 {
        "missed the grasp: handle not pulled"
    } else if handle < CLEAR_RAD && max_open < 1.0 {
        "handle not pulled far enough: latch holds"
    } else if max_open < 1.0 {
        "handle slipped out at the start of the pull"
    } else {
        "handle slipped out while pulling the drawer"
    }
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn config(noise: bool) -> SimConfig {
    let mut p = SimParams {
        task_frame_site: Some("task".into()),
        object_joints: vec!["drawer".into(), "handle".into()],
        gripper: Some(GripperParams {
            actuators: vec!["finger_top".into(), "finger_bot".into()],
            open: 0.025,
            closed: -0.0025,
        }),
        ..SimParams::default()
    };
    if !noise {
        p.skill.noise_sigma_cm = 0.0;
    }
    p.check().expect("valid sim params")
}

/// Runs the demonstration skills `seq` (indices into `DEMO`) from reset, on episode `ep`'s
/// random stream, a probe after each skill; returns the end states and the time used.
fn run(w: &mut World<FloatingEe>, ep: u64, seq: &[usize]) -> (Vec<Step>, f64) {
    w.reset();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ep);
    let mut time = 0.0;
    let mut steps = Vec::new();
    for &k in seq {
        if time >= LIMIT_S {
            break;
        }
        let (goal, gripper) = DEMO[k];
        let skill = Skill {
            goal: Pose::at(goal),
            gripper,
        };
        let o = match w.execute(&skill, &mut rng, LIMIT_S - time) {
            Ok(o) => o,
            Err(e) => {
                println!("ep {ep}: skill {} error {e}", k + 1);
                break;
            }
        };
        time += o.duration_s;
        let hold = w.hold_position_cm();
        let lag = norm(&[
            hold[0] - o.state.position_cm[0],
            hold[1] - o.state.position_cm[1],
            hold[2] - o.state.position_cm[2],
        ]);
        let pr = match w.probe() {
            Ok(p) => p,
            Err(e) => {
                println!("ep {ep}: probe after skill {} error {e}", k + 1);
                break;
            }
        };
        time += pr.duration_s;
        let s = &o.state;
        // Finger opening: qpos of finger_top + finger_bot (model order: drawer, handle, ee_x,
        // ee_y, ee_z, finger_top, finger_bot), cm; 0 = both pads on the bar's surface.
        let q = w.data().qpos();
        debug_assert!((q[0] * 100.0 - s.objects[0]).abs() < 1e-9);
        let grip = (q[5] + q[6]) * 100.0;
        let after = w.state();
        steps.push(Step {
            p: s.position_cm,
            o: [s.objects[0], s.objects[1]],
            m: pr.result.mode(),
            stop: o.stop,
            k,
            grip,
            lag,
            drift: norm(&[
                after.position_cm[0] - s.position_cm[0],
                after.position_cm[1] - s.position_cm[1],
                after.position_cm[2] - s.position_cm[2],
            ]),
        });
    }
    (steps, time)
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let quiet = std::env::args().any(|a| a == "quiet");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/tasks/drawer_floating.xml");
    let mut w = World::<FloatingEe>::from_xml_path(&path, &FloatingParams::default(), config(true))
        .expect("drawer model loads");
    let t = std::time::Instant::now();
    let mut episodes: Vec<(Vec<Step>, &'static str, f64)> = Vec::new();
    let all: Vec<usize> = (0..DEMO.len()).collect();
    for ep in 0..n {
        let (steps, time) = run(&mut w, ep, &all);
        let class = classify(&steps);
        if !quiet {
            let mut line = String::new();
            for s in &steps {
                line += &format!(
                    " [{:5.2} {:6.2} {:5.2} d{:5.2} h{:4.2}|{:4.2} {:4.2} {:4.2} {}]",
                    s.p[0],
                    s.p[1],
                    s.p[2],
                    s.o[0],
                    s.o[1],
                    s.m[0],
                    s.m[1],
                    s.m[2],
                    match s.stop {
                        Stop::Settled => "S",
                        Stop::Stalled => "X",
                        Stop::TimedOut => "T",
                    }
                );
            }
            println!("{ep:3} t={time:4.1}{line} {class}");
        }
        episodes.push((steps, class, time));
    }
    let elapsed = t.elapsed().as_secs_f64();

    let mut classes: Vec<(&str, usize)> = Vec::new();
    for (_, c, _) in &episodes {
        match classes.iter_mut().find(|(k, _)| k == c) {
            Some((_, k)) => *k += 1,
            None => classes.push((c, 1)),
        }
    }
    classes.sort_by_key(|c| std::cmp::Reverse(c.1));
    let ok = episodes.iter().filter(|e| e.1 == "success").count();
    println!("\n== Drawer, floating gripper: {n} episodes in {elapsed:.1} s");
    println!("outcome                                       count  share");
    for (c, k) in &classes {
        let seeds: Vec<String> = episodes
            .iter()
            .enumerate()
            .filter(|(_, e)| e.1 == *c)
            .take(6)
            .map(|(i, _)| i.to_string())
            .collect();
        println!(
            "{c:<46}{k:5}  {:5.3}  seeds {}",
            *k as f64 / n as f64,
            seeds.join(",")
        );
    }
    println!("success_rate: {:.3}", ok as f64 / n.max(1) as f64);
    let mean_t: f64 = episodes.iter().map(|e| e.2).sum::<f64>() / n.max(1) as f64;
    println!("mean episode time (skills + probes): {mean_t:.1} s");

    println!("\n== o_m = diag(A) per contact state (mean, sd over skill end states)");
    let mut states: Vec<(&str, Vec<[f64; 3]>)> = Vec::new();
    for (steps, _, _) in &episodes {
        for s in steps {
            let k = contact_state(s);
            match states.iter_mut().find(|(n, _)| *n == k) {
                Some((_, v)) => v.push(s.m),
                None => states.push((k, vec![s.m])),
            }
        }
    }
    for (k, v) in &states {
        let c = v.len() as f64;
        let mean: Vec<f64> = (0..3)
            .map(|i| v.iter().map(|m| m[i]).sum::<f64>() / c)
            .collect();
        let sd: Vec<f64> = (0..3)
            .map(|i| (v.iter().map(|m| (m[i] - mean[i]).powi(2)).sum::<f64>() / c).sqrt())
            .collect();
        println!(
            "{k:<46}n={:<5} ({:.2} {:.2} {:.2}) sd ({:.2} {:.2} {:.2})",
            v.len(),
            mean[0],
            mean[1],
            mean[2],
            sd[0],
            sd[1],
            sd[2]
        );
    }

    println!(
        "\n== probe return error per skill: |position after the probe - before| (median, 95th pct, max), cm"
    );
    for (i, name) in NAMES.iter().enumerate() {
        let mut d: Vec<f64> = episodes
            .iter()
            .filter_map(|e| e.0.get(i))
            .map(|s| s.drift)
            .collect();
        if d.is_empty() {
            continue;
        }
        d.sort_by(f64::total_cmp);
        println!(
            "{}: {name:<9} {:.3} {:.3} {:.3}",
            i + 1,
            d[d.len() / 2],
            d[(d.len() * 95 / 100).min(d.len() - 1)],
            d[d.len() - 1]
        );
    }

    println!(
        "\n== hold-target lag at skill end (the probe's preload): median, max, count > 1 cm, count > 1 cm among Settled ends"
    );
    for (i, name) in NAMES.iter().enumerate() {
        let ends: Vec<&Step> = episodes.iter().filter_map(|e| e.0.get(i)).collect();
        let mut d: Vec<f64> = ends.iter().map(|s| s.lag).collect();
        if d.is_empty() {
            continue;
        }
        d.sort_by(f64::total_cmp);
        let big = ends.iter().filter(|s| s.lag > 1.0).count();
        let big_settled = ends
            .iter()
            .filter(|s| s.lag > 1.0 && s.stop == Stop::Settled)
            .count();
        println!(
            "{}: {name:<9} {:.3} {:.3} {big} {big_settled}",
            i + 1,
            d[d.len() / 2],
            d[d.len() - 1]
        );
    }

    println!("\n== stop reasons per skill (settled/stalled/timed out)");
    for (i, name) in NAMES.iter().enumerate() {
        let mut c = [0usize; 3];
        for (steps, _, _) in &episodes {
            if let Some(s) = steps.get(i) {
                c[match s.stop {
                    Stop::Settled => 0,
                    Stop::Stalled => 1,
                    Stop::TimedOut => 2,
                }] += 1;
            }
        }
        println!("{}: {name:<9} {:4} {:4} {:4}", i + 1, c[0], c[1], c[2]);
    }

    // Near-nominal errors: the state vector s = (x, y, z, drawer cm, handle rad) of each
    // failing episode after each skill vs the nearest nominal state (successful episodes,
    // same skill): pose distance (position and object coordinates, as the learning code sees
    // s) and the o_m difference.
    println!(
        "\n== errors vs nearest nominal state after the same skill (median |s - s_nom| over (x,y,z,drawer,handle), median |o_m diff|, share within 2, share with D_z = |ds| + |do_m| < 2 to some nominal state)"
    );
    let vec_s = |s: &Step| [s.p[0], s.p[1], s.p[2], s.o[0], s.o[1]];
    for (c, _) in classes.iter().filter(|(c, _)| *c != "success") {
        for (i, name) in NAMES.iter().enumerate() {
            let mut d = Vec::new();
            let mut dm = Vec::new();
            let mut dz = Vec::new();
            for (steps, _, _) in episodes.iter().filter(|e| e.1 == *c) {
                let Some(s) = steps.get(i) else { continue };
                let pairs: Vec<(f64, f64)> = episodes
                    .iter()
                    .filter(|e| e.1 == "success")
                    .filter_map(|e| e.0.get(i))
                    .map(|q| {
                        let (a, b) = (vec_s(s), vec_s(q));
                        let dp: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
                        let dmv = [s.m[0] - q.m[0], s.m[1] - q.m[1], s.m[2] - q.m[2]];
                        (norm(&dp), norm(&dmv))
                    })
                    .collect();
                let best = pairs.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some(z) = pairs.iter().map(|(a, b)| a + b).min_by(f64::total_cmp) {
                    dz.push(z);
                }
                if let Some((a, b)) = best {
                    d.push(a);
                    dm.push(b);
                }
            }
            if d.is_empty() {
                continue;
            }
            let within = d.iter().filter(|&&v| v < 2.0).count() as f64 / d.len() as f64;
            let within_z = dz.iter().filter(|&&v| v < 2.0).count() as f64 / dz.len().max(1) as f64;
            d.sort_by(f64::total_cmp);
            dm.sort_by(f64::total_cmp);
            println!(
                "{c:<46} after {}:{:<9} n={:<4} dist {:5.2}  o_m diff {:4.2}  within 2 {:4.2}  D_z < 2 {:4.2}",
                i + 1,
                name,
                d.len(),
                d[d.len() / 2],
                dm[dm.len() / 2],
                within,
                within_z
            );
        }
    }

    // The same against the nominal mean (the centre of the nominal cluster after that skill).
    println!(
        "\n== errors vs the mean nominal state after the same skill (median distance of s, mean o_m of the error, mean o_m nominal, |difference of means|)"
    );
    let sv = |s: &Step| -> Vec<f64> { vec![s.p[0], s.p[1], s.p[2], s.o[0], s.o[1]] };
    let mean_of = |v: &[Vec<f64>]| -> Vec<f64> {
        let n = v.len().max(1) as f64;
        (0..v.first().map_or(0, |x| x.len()))
            .map(|i| v.iter().map(|x| x[i]).sum::<f64>() / n)
            .collect()
    };
    for (c, _) in classes.iter().filter(|(c, _)| *c != "success") {
        for (i, name) in NAMES.iter().enumerate() {
            let nom: Vec<&Step> = episodes
                .iter()
                .filter(|e| e.1 == "success")
                .filter_map(|e| e.0.get(i))
                .collect();
            let err: Vec<&Step> = episodes
                .iter()
                .filter(|e| e.1 == *c)
                .filter_map(|e| e.0.get(i))
                .collect();
            if nom.is_empty() || err.is_empty() {
                continue;
            }
            let nom_s = mean_of(&nom.iter().map(|s| sv(s)).collect::<Vec<_>>());
            let nom_m = mean_of(&nom.iter().map(|s| s.m.to_vec()).collect::<Vec<_>>());
            let err_m = mean_of(&err.iter().map(|s| s.m.to_vec()).collect::<Vec<_>>());
            let mut d: Vec<f64> = err
                .iter()
                .map(|s| {
                    let v = sv(s);
                    norm(&v.iter().zip(&nom_s).map(|(a, b)| a - b).collect::<Vec<_>>())
                })
                .collect();
            d.sort_by(f64::total_cmp);
            let dm = norm(
                &err_m
                    .iter()
                    .zip(&nom_m)
                    .map(|(a, b)| a - b)
                    .collect::<Vec<_>>(),
            );
            println!(
                "{c:<46} after {}:{:<9} n={:<4} dist {:5.2}  o_m ({:.2} {:.2} {:.2}) vs ({:.2} {:.2} {:.2})  |diff| {:.2}",
                i + 1,
                name,
                err.len(),
                d[d.len() / 2],
                err_m[0],
                err_m[1],
                err_m[2],
                nom_m[0],
                nom_m[1],
                nom_m[2],
                dm
            );
        }
    }

    let mut exact =
        World::<FloatingEe>::from_xml_path(&path, &FloatingParams::default(), config(false))
            .expect("drawer model loads");
    let (steps, _) = run(&mut exact, 0, &all);
    println!("\n== noise-free demonstration: {}", classify(&steps));
    for (s, name) in steps.iter().zip(NAMES) {
        println!(
            "  {name:<9} ({:5.2} {:6.2} {:5.2}) drawer {:5.2} cm handle {:4.2} rad  o_m ({:.2} {:.2} {:.2})  {:?}  [{}]",
            s.p[0],
            s.p[1],
            s.p[2],
            s.o[0],
            s.o[1],
            s.m[0],
            s.m[1],
            s.m[2],
            s.stop,
            contact_state(s)
        );
    }

    // Recovery in principle: replay each failed episode up to the erroneous skill, then
    // re-grasp (back to the pre-grasp, reach, close) and execute the rest of the
    // demonstration, on the same random stream.
    println!(
        "\n== recovery check: after the erroneous skill, re-grasp from the pre-grasp and finish the demonstration"
    );
    let mut rec: Vec<(&str, usize, usize)> = Vec::new();
    for (ep, (_, c, _)) in episodes.iter().enumerate() {
        let upto = match *c {
            "success" => continue,
            "missed the grasp: handle not pulled" => 3,
            "handle not pulled far enough: latch holds" => 4,
            "handle slipped out at the start of the pull" => 4,
            _ => 5,
        };
        let mut seq: Vec<usize> = (0..upto).collect();
        seq.extend(0..DEMO.len());
        let (steps, _) = run(&mut w, ep as u64, &seq);
        let ok = steps.last().is_some_and(in_goal);
        match rec.iter_mut().find(|r| r.0 == *c) {
            Some(r) => {
                r.1 += 1;
                r.2 += ok as usize;
            }
            None => rec.push((c, 1, ok as usize)),
        }
    }
    for (c, tried, ok) in &rec {
        println!("{c:<46} recovered {ok}/{tried}");
    }
}
