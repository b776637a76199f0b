//! Pictures of the tasks (feature `renderer`; headless EGL).
#![cfg(feature = "renderer")]

use experiments::picture::task_pictures;
use experiments::task::Task;

#[test]
fn task_pictures_show_a_scene() {
    let dir = std::env::temp_dir().join(format!("experiments-pictures-{}", std::process::id()));
    let task = Task::named("maze").unwrap();
    let files = task_pictures(&task, &dir).unwrap();
    assert_eq!(files.len(), 2);
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
        // Not a blank frame: a decoded picture has many distinct colours. A PNG of a uniform
        // 640 x 480 image compresses to a few kB; a scene does not.
        assert!(
            bytes.len() > 10_000,
            "{}: {} bytes",
            f.display(),
            bytes.len()
        );
    }
}
