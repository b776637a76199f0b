//! Scratch: calibrate the Keyhole task (assets/tasks/keyhole_floating.xml) on the floating
//! key. Runs the 4-skill demonstration N times with 1 cm action noise (episode `ep` seeded with
//! `ChaCha8Rng::seed_from_u64(ep)`), prints per-skill end states, `o_m` and stop reasons, the
//! failure modes with their frequencies, `o_m` per contact state, and how close the errors end
//! to nominal states (pose distance and `o_m` difference).
//!
//! `cargo run --release -p experiments --example keyhole_scratch -- 200 [quiet]`
use rand::SeedableRng;
use sim_mujoco::*;

/// The demonstration: goals of the key's tip in the task frame, cm.
const DEMO: [[f64; 3]; 4] = [
    [0.0, 0.0, 1.5],  // 1 approach: above the opening
    [0.0, 0.0, -1.4], // 2 insert: through the opening into the cavity
    [6.3, 0.0, -1.4], // 3 slide: along the slot, against its closed end
    [6.3, 0.0, 0.0],  // 4 seat: pull up (and on into the end), the bit catches under the lip
];
const NAMES: [&str; 4] = ["approach", "insert", "slide", "seat"];
const LIMIT_S: f64 = 60.0;

/// Goal region G: the bit captured under the lip (tip below -0.8 cm), within 1 cm of the slot's
/// closed end (where the bit's centre stops at x = 5.3 cm), shaft in the slot (|y| < 1 cm).
fn in_goal(p: &[f64; 3]) -> bool {
    p[0] >= 4.3 && p[2] <= -0.8 && p[1].abs() < 1.0
}

/// Contact state of the key from its pose (for the o_m table).
fn contact_state(p: &[f64; 3]) -> &'static str {
    let (x, y, z) = (p[0], p[1], p[2]);
    if z > 0.15 {
        if x > 4.4 && z < 1.6 {
            "above plate, at end stop"
        } else {
            "free (above plate)"
        }
    } else if z > -0.3 {
        if x > 4.9 {
            "on plate, at end stop"
        } else {
            "on plate / lip"
        }
    } else if z > -0.9 {
        "bit in the opening / half in"
    } else if x < 1.0 {
        "in cavity under opening"
    } else if x < 2.7 {
        "in cavity, shaft at funnel/mouth"
    } else if x < 4.9 {
        if y.abs() < 1.0 {
            "in cavity, shaft in slot"
        } else {
            "in cavity, off slot"
        }
    } else {
        "in cavity, at closed end"
    }
}

struct Step {
    p: [f64; 3],
    m: [f64; 3],
    stop: Stop,
    /// How far the probe left the end-effector from where it started, cm.
    drift: f64,
    /// Distance from the end-effector to the controller's hold target when the skill ended
    /// (the preload the probe starts from), cm.
    lag: f64,
}

fn classify(steps: &[Step]) -> &'static str {
    let fin = steps.last().map(|s| s.p).unwrap_or([0.0; 3]);
    if in_goal(&fin) {
        return "success";
    }
    let ins = steps.get(1).map(|s| s.p).unwrap_or([0.0; 3]);
    let sl = steps.get(2).map(|s| s.p).unwrap_or([0.0; 3]);
    if fin[2] > -0.3 {
        if ins[2] > -0.3 {
            "missed the opening: key rides on the plate"
        } else if sl[2] > -0.3 {
            "shallow insert, lifted out during the slide"
        } else {
            "pulled out of the cavity by the seat"
        }
    } else if fin[0] < 2.7 {
        if sl[2] > -1.0 {
            "bit caught on the lip at the slot mouth"
        } else {
            "shaft jammed at the slot mouth"
        }
    } else if fin[0] < 4.3 {
        "stopped short in the slot"
    } else {
        "other"
    }
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Runs the demonstration skills `seq` (indices into `DEMO`) from reset, episode `ep`'s random
/// stream, a probe after each skill; returns the end states and the time used.
fn run(w: &mut World<FloatingEe>, ep: u64, seq: &[usize]) -> (Vec<Step>, f64) {
    w.reset();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ep);
    let mut time = 0.0;
    let mut steps = Vec::new();
    for &k in seq {
        if time >= LIMIT_S {
            break;
        }
        let o = match w.execute(&Skill::to(DEMO[k]), &mut rng, LIMIT_S - time) {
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
        let after = w.state().position_cm;
        let before = o.state.position_cm;
        steps.push(Step {
            p: before,
            m: pr.result.mode(),
            stop: o.stop,
            lag,
            drift: norm(&[
                after[0] - before[0],
                after[1] - before[1],
                after[2] - before[2],
            ]),
        });
    }
    (steps, time)
}

/// Replays episode `ep` and prints every probe's samples and fitted `A` (for reproducing odd
/// `o_m` readings): `keyhole_scratch -- detail EP`.
fn detail(w: &mut World<FloatingEe>, ep: u64) {
    w.reset();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ep);
    for (k, g) in DEMO.iter().enumerate() {
        let o = w.execute(&Skill::to(*g), &mut rng, LIMIT_S).expect("skill");
        let p = w.probe().expect("probe");
        let a = &p.result.fit.a;
        println!(
            "skill {} {}: end ({:.3} {:.3} {:.3}) {:?}, o_m ({:.2} {:.2} {:.2}), residual {:.3} cm",
            k + 1,
            NAMES[k],
            o.state.position_cm[0],
            o.state.position_cm[1],
            o.state.position_cm[2],
            o.stop,
            p.result.fit.diag[0],
            p.result.fit.diag[1],
            p.result.fit.diag[2],
            p.result.fit.residual_cm
        );
        println!(
            "  A = [{:.2} {:.2} {:.2}; {:.2} {:.2} {:.2}; {:.2} {:.2} {:.2}]",
            a[0][0], a[0][1], a[0][2], a[1][0], a[1][1], a[1][2], a[2][0], a[2][1], a[2][2]
        );
        for smp in &p.result.samples {
            println!(
                "  dx_d ({:5.2} {:5.2} {:5.2}) -> dx ({:6.3} {:6.3} {:6.3})",
                smp.dx_d[0], smp.dx_d[1], smp.dx_d[2], smp.dx[0], smp.dx[1], smp.dx[2]
            );
        }
    }
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let quiet = std::env::args().any(|a| a == "quiet");
    let cfg = SimParams {
        task_frame_site: Some("task".into()),
        ..SimParams::default()
    }
    .check()
    .expect("valid sim params");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/tasks/keyhole_floating.xml");
    let mut w = World::<FloatingEe>::from_xml_path(&path, &FloatingParams::default(), cfg)
        .expect("keyhole model loads");
    let t = std::time::Instant::now();
    if std::env::args().nth(1).as_deref() == Some("detail") {
        let ep = std::env::args()
            .nth(2)
            .and_then(|a| a.parse().ok())
            .unwrap_or(0);
        detail(&mut w, ep);
        return;
    }
    let mut episodes: Vec<(Vec<Step>, &'static str, f64)> = Vec::new();
    // Probe at the start state too (o_m of the free key).
    let p0 = w.probe().expect("probe");
    let start_mode = p0.result.mode();
    for ep in 0..n {
        let (steps, time) = run(&mut w, ep, &[0, 1, 2, 3]);
        let class = classify(&steps);
        if !quiet {
            let mut line = String::new();
            for s in &steps {
                line += &format!(
                    " [{:5.2} {:5.2} {:5.2}|{:4.2} {:4.2} {:4.2} {:?}]",
                    s.p[0], s.p[1], s.p[2], s.m[0], s.m[1], s.m[2], s.stop
                );
            }
            println!("{ep:3} t={time:4.1}{line} {class}");
        }
        episodes.push((steps, class, time));
    }
    let elapsed = t.elapsed().as_secs_f64();

    // Failure modes.
    let mut classes: Vec<(&str, usize)> = Vec::new();
    for (_, c, _) in &episodes {
        match classes.iter_mut().find(|(k, _)| k == c) {
            Some((_, k)) => *k += 1,
            None => classes.push((c, 1)),
        }
    }
    classes.sort_by_key(|c| std::cmp::Reverse(c.1));
    let ok = episodes.iter().filter(|e| e.1 == "success").count();
    println!("\n== Keyhole, floating key: {n} episodes in {elapsed:.1} s");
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

    // o_m per contact state (all skill end states).
    println!("\n== o_m = diag(A) per contact state (mean, sd over skill end states)");
    println!(
        "start (free)                                  n=1     ({:.2} {:.2} {:.2})",
        start_mode[0], start_mode[1], start_mode[2]
    );
    let mut states: Vec<(&str, Vec<[f64; 3]>)> = Vec::new();
    for (steps, _, _) in &episodes {
        for s in steps {
            let k = contact_state(&s.p);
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

    // Stop reasons per skill.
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

    // Near-nominal errors: for each failure mode and skill, the end states' pose distance to
    // the nearest nominal end state of the same skill (successful episodes) and the o_m
    // difference to that state.
    println!(
        "\n== errors vs nearest nominal state after the same skill (median pose distance cm, median |o_m diff|, share within 2 cm, share with D_z = |ds| + |do_m| < 2 to some nominal state)"
    );
    for (c, _) in classes.iter().filter(|(c, _)| *c != "success") {
        for (i, name) in NAMES.iter().enumerate() {
            let mut d = Vec::new();
            let mut dm = Vec::new();
            let mut dz = Vec::new();
            for (steps, cl, _) in episodes.iter().filter(|e| e.1 == *c) {
                let _ = cl;
                let Some(s) = steps.get(i) else { continue };
                let pairs: Vec<(f64, f64)> = episodes
                    .iter()
                    .filter(|e| e.1 == "success")
                    .filter_map(|e| e.0.get(i))
                    .map(|q| {
                        let dp = [s.p[0] - q.p[0], s.p[1] - q.p[1], s.p[2] - q.p[2]];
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
                "{c:<46} after {}:{:<9} n={:<4} dist {:5.2}  o_m diff {:4.2}  within 2 cm {:4.2}  D_z < 2 {:4.2}",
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

    // Noise-free demonstration.
    // The same against the nominal mean (the centre of the nominal cluster after that skill).
    println!(
        "\n== errors vs the mean nominal state after the same skill (median distance of s, mean o_m of the error, mean o_m nominal, |difference of means|)"
    );
    let sv = |s: &Step| -> Vec<f64> { s.p.to_vec() };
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

    let mut exact = World::<FloatingEe>::from_xml_path(
        &path,
        &FloatingParams::default(),
        SimParams {
            task_frame_site: Some("task".into()),
            skill: SkillParams {
                noise_sigma_cm: 0.0,
                ..SkillParams::default()
            },
            ..SimParams::default()
        }
        .check()
        .expect("valid sim params"),
    )
    .expect("keyhole model loads");
    let (steps, _) = run(&mut exact, 0, &[0, 1, 2, 3]);
    println!("\n== noise-free demonstration: {}", classify(&steps));
    for (s, name) in steps.iter().zip(NAMES) {
        println!(
            "  {name:<9} ({:5.2} {:5.2} {:5.2})  o_m ({:.2} {:.2} {:.2})  {:?}  [{}]",
            s.p[0],
            s.p[1],
            s.p[2],
            s.m[0],
            s.m[1],
            s.m[2],
            s.stop,
            contact_state(&s.p)
        );
    }

    // Recovery in principle: replay each failed episode up to the skill that made the error,
    // then backtrack to the previous demonstrated goal and execute the rest of the
    // demonstration (same random stream, so the recovery skills are noisy too).
    println!(
        "\n== recovery check: after the erroneous skill k, redo skill k-1's goal (the approach after a pull-out), then the rest"
    );
    let mut rec: Vec<(&str, usize, usize)> = Vec::new();
    for (ep, (_, c, _)) in episodes.iter().enumerate() {
        let k = match *c {
            "missed the opening: key rides on the plate" => 1,
            "bit caught on the lip at the slot mouth" | "shaft jammed at the slot mouth" => 2,
            "shallow insert, lifted out during the slide" => 2,
            "stopped short in the slot" => 2,
            "pulled out of the cavity by the seat" => 3,
            _ => continue,
        };
        // One step back; a key pulled out by the seat is above the plate, where one step
        // back (the slide goal) lands it on the plate, so it goes back to the approach.
        let back = if k == 3 { 0 } else { k - 1 };
        let mut seq: Vec<usize> = (0..=k).collect();
        seq.extend(back..4);
        let (steps, _) = run(&mut w, ep as u64, &seq);
        let ok = classify(&steps) == "success";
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
