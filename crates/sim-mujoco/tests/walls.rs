//! The scene's walls ([`World::wall_boxes_cm`]): the shipped Maze scenes against their MJCF
//! text, and the rule's edges (rotated, unnamed, in a body, not a box) on a small scene.

use sim_mujoco::{
    FloatingEe, FloatingParams, Robot, Sawyer, SawyerParams, SimParams, WallBox, World,
};

fn task_file(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/tasks")
        .join(name)
}

fn params() -> SimParams {
    SimParams {
        task_frame_site: Some("task".into()),
        ..SimParams::default()
    }
}

/// The three numbers of attribute `name` in the text of one tag.
fn vec3(tag: &str, name: &str) -> [f64; 3] {
    let key = format!(" {name}=\"");
    let start = tag.find(&key).unwrap() + key.len();
    let end = start + tag[start..].find('"').unwrap();
    let v: Vec<f64> = tag[start..end]
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

/// What the MJCF text says, converted by hand: the name, centre and half-sizes (cm, task
/// frame: positions minus the `task` site's) of every `<geom class="wall">` line.
fn walls_in_text(path: &std::path::Path) -> Vec<(String, [f64; 3], [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap();
    let task = text
        .lines()
        .find(|l| l.contains("<site name=\"task\""))
        .unwrap();
    let origin = vec3(task, "pos");
    text.lines()
        .filter(|l| l.contains("<geom") && l.contains("class=\"wall\""))
        .map(|l| {
            let name = l
                .split("name=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            let (p, s) = (vec3(l, "pos"), vec3(l, "size"));
            (
                name.to_owned(),
                std::array::from_fn(|k| 100.0 * (p[k] - origin[k])),
                s.map(|x| 100.0 * x),
            )
        })
        .collect()
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
}

const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

fn assert_walls_match_text<R: Robot>(world: &World<R>, file: &str) {
    let walls = world.wall_boxes_cm();
    let text = walls_in_text(&task_file(file));
    assert_eq!(walls.len(), 7, "{file}: {walls:?}");
    assert_eq!(walls.len(), text.len(), "{file}");
    for (w, (name, centre, half)) in walls.iter().zip(&text) {
        assert_eq!(&w.name, name, "{file}");
        assert!(close(w.centre_cm, *centre), "{file}: {w:?} vs {centre:?}");
        assert!(close(w.half_size_cm, *half), "{file}: {w:?} vs {half:?}");
        assert_eq!(w.rotation, IDENTITY, "{file}: {w:?}");
    }
    // Two walls by hand (docs: the outer bottom wall and block 3), the same in both scenes.
    let by_name = |n: &str| walls.iter().find(|w| w.name == n).unwrap();
    let bottom = by_name("outer_bottom");
    assert!(close(bottom.centre_cm, [7.25, -3.5, 1.0]), "{bottom:?}");
    assert!(close(bottom.half_size_cm, [10.75, 0.5, 4.0]), "{bottom:?}");
    let (lo, hi) = bottom.bounds_cm();
    assert!(
        close(lo, [-3.5, -4.0, -3.0]) && close(hi, [18.0, -3.0, 5.0]),
        "{lo:?} {hi:?}"
    );
    let block_3 = by_name("block_3");
    assert!(close(block_3.centre_cm, [9.75, 34.5, 1.0]), "{block_3:?}");
    assert!(close(block_3.half_size_cm, [7.25, 5.5, 4.0]), "{block_3:?}");
    // The table is a box in the world body too, but not of class `wall`.
    assert!(walls.iter().all(|w| w.name != "table"));
}

#[test]
fn maze_floating_walls_are_the_mjcf_walls_in_the_task_frame() {
    let world = World::<FloatingEe>::from_xml_path(
        task_file("maze_floating.xml"),
        &FloatingParams::default(),
        params().check().unwrap(),
    )
    .unwrap();
    assert_walls_match_text(&world, "maze_floating.xml");
}

#[test]
fn maze_sawyer_walls_are_the_mjcf_walls_in_the_task_frame() {
    let robot = SawyerParams {
        site: "ee".into(),
        ..SawyerParams::default()
    };
    let world = World::<Sawyer>::from_xml_path(
        task_file("maze_sawyer.xml"),
        &robot,
        params().check().unwrap(),
    )
    .unwrap();
    assert_walls_match_text(&world, "maze_sawyer.xml");
}

#[test]
fn drawer_and_keyhole_scenes_have_no_walls() {
    for file in ["drawer_floating.xml", "keyhole_floating.xml"] {
        let world = World::<FloatingEe>::from_xml_path(
            task_file(file),
            &FloatingParams::default(),
            params().check().unwrap(),
        )
        .unwrap();
        assert_eq!(world.wall_boxes_cm(), Vec::<WallBox>::new(), "{file}");
    }
}

/// A floating end-effector, the task frame 10 cm up, and geoms of class `wall` that are
/// (`a`, `turned`) and are not (unnamed, a sphere, inside a body) walls.
const XML: &str = r#"
<mujoco>
  <default>
    <default class="wall">
      <geom type="box" size="0.01 0.02 0.03"/>
    </default>
  </default>
  <worldbody>
    <geom name="a" class="wall" pos="0.1 0 0.1"/>
    <geom class="wall" pos="0.2 0 0.1"/>
    <geom name="turned" class="wall" pos="0 0.3 0.1" euler="0 0 90" size="0.05 0.01 0.02"/>
    <geom name="ball" class="wall" type="sphere" size="0.01" pos="0 -0.3 0.1"/>
    <geom name="floor_box" type="box" size="1 1 0.01" pos="0 0 -0.01"/>
    <body name="ee_body" pos="0 0 0.1">
      <joint name="ee_x" type="slide" axis="1 0 0"/>
      <joint name="ee_y" type="slide" axis="0 1 0"/>
      <joint name="ee_z" type="slide" axis="0 0 1"/>
      <geom type="sphere" size="0.01" mass="0.3"/>
      <site name="ee"/>
    </body>
    <body name="shelf" pos="0.5 0.5 0">
      <geom name="on_shelf" class="wall"/>
    </body>
    <site name="task" pos="0 0 0.1"/>
  </worldbody>
</mujoco>"#;

#[test]
fn walls_are_named_boxes_of_class_wall_in_the_world_body() {
    let config = params().check().unwrap();
    let world =
        World::<FloatingEe>::from_xml_str(XML, &FloatingParams::default(), config.clone()).unwrap();
    let walls = world.wall_boxes_cm();
    let names: Vec<&str> = walls.iter().map(|w| w.name.as_str()).collect();
    assert_eq!(names, ["a", "turned"]);
    assert!(
        close(walls[0].centre_cm, [10.0, 0.0, 0.0]),
        "{:?}",
        walls[0]
    );
    assert!(
        close(walls[0].half_size_cm, [1.0, 2.0, 3.0]),
        "{:?}",
        walls[0]
    );
    let (lo, hi) = walls[0].bounds_cm();
    assert!(
        close(lo, [9.0, -2.0, -3.0]) && close(hi, [11.0, 2.0, 3.0]),
        "{lo:?} {hi:?}"
    );

    // Turned 90 degrees about z: its own x axis is the task y axis.
    let turned = &walls[1];
    assert!(close(turned.centre_cm, [0.0, 30.0, 0.0]), "{turned:?}");
    assert!(close(turned.half_size_cm, [5.0, 1.0, 2.0]), "{turned:?}");
    let r = turned.rotation;
    assert!(close([r[0], r[3], r[6]], [0.0, 1.0, 0.0]), "{turned:?}");
    let (lo, hi) = turned.bounds_cm();
    assert!(
        close(lo, [-1.0, 25.0, -2.0]) && close(hi, [1.0, 35.0, 2.0]),
        "{lo:?} {hi:?}"
    );

    // A model compiled elsewhere has no classes left: no walls.
    let model = mujoco_rs::prelude::MjModel::from_xml_string(XML).unwrap();
    let world = World::<FloatingEe>::from_model(model, &FloatingParams::default(), config).unwrap();
    assert!(world.wall_boxes_cm().is_empty());
}
