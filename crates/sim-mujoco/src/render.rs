//! Offscreen pictures of a world (feature `renderer`: mujoco-rs' renderer over headless EGL;
//! on Debian the packages `libegl1 libegl-mesa0 libgl1-mesa-dri`, installed by
//! `scripts/install-system-deps`).

use std::path::Path;

use mujoco_rs::prelude::MjvCamera;
use mujoco_rs::renderer::{MjRenderer, png};

use crate::robot::Robot;
use crate::world::World;

/// What can go wrong rendering or saving a picture.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The renderer could not be created or could not draw (no EGL display, buffer too small).
    #[error(
        "rendering failed: {0} (headless rendering needs EGL: run scripts/install-system-deps; \
         pictures larger than the model's <visual><global offwidth/offheight> are refused)"
    )]
    Renderer(String),
    /// A picture could not be written.
    #[error("{path}")]
    Write {
        /// The file.
        path: String,
        /// What failed.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A free camera looking at a point of the task frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Point looked at, task frame, cm.
    pub lookat_cm: [f64; 3],
    /// Distance from the point, m.
    pub distance_m: f64,
    /// Azimuth, degrees (MuJoCo's convention).
    pub azimuth_deg: f64,
    /// Elevation, degrees (negative looks down).
    pub elevation_deg: f64,
}

/// An RGB picture, row-major from the top, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Picture {
    /// The pictures side by side (a filmstrip), with a `gap`-pixel white margin between them;
    /// shorter pictures are padded white at the bottom. `None` for no pictures.
    pub fn filmstrip(pictures: &[Picture], gap: u32) -> Option<Picture> {
        let height = pictures.iter().map(|p| p.height).max()?;
        let width =
            pictures.iter().map(|p| p.width).sum::<u32>() + gap * (pictures.len() as u32 - 1);
        let mut rgb = vec![255u8; (width * height * 3) as usize];
        let mut x0 = 0u32;
        for p in pictures {
            for y in 0..p.height {
                let src = &p.rgb[(y * p.width * 3) as usize..((y + 1) * p.width * 3) as usize];
                let start = ((y * width + x0) * 3) as usize;
                rgb[start..start + src.len()].copy_from_slice(src);
            }
            x0 += p.width + gap;
        }
        Some(Picture { width, height, rgb })
    }

    /// Writes the picture as PNG (temporary file, then renamed over `path`).
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        let tmp = path.with_extension("png.tmp");
        let result = (|| -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
            let file = std::fs::File::create(&tmp)?;
            let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::Fast);
            let mut w = enc.write_header()?;
            w.write_image_data(&self.rgb)?;
            w.finish()?;
            std::fs::rename(&tmp, path)?;
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result.map_err(|source| RenderError::Write {
            path: path.display().to_string(),
            source,
        })
    }
}

/// Takes pictures of a world (one renderer, reused).
pub struct Snapshotter {
    renderer: MjRenderer,
    width: u32,
    height: u32,
}

impl std::fmt::Debug for Snapshotter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Snapshotter")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish()
    }
}

impl Snapshotter {
    /// A renderer for `world`'s model at `width x height` pixels (at most the model's
    /// offscreen buffer, `<visual><global offwidth offheight>`, 640 x 480 unless set).
    pub fn new<R: Robot>(world: &World<R>, width: u32, height: u32) -> Result<Self, RenderError> {
        let mut renderer = MjRenderer::builder()
            .width(width)
            .height(height)
            .rgb(true)
            .depth(false)
            .build(world.data().model())
            .map_err(|e| RenderError::Renderer(e.to_string()))?;
        // Show every geom group up to 5: the collision-only Sawyer's geoms are group 3.
        renderer.opts_mut().geomgroup = [1; 6];
        Ok(Self {
            renderer,
            width,
            height,
        })
    }

    /// A picture of the world's current state through `camera`.
    pub fn capture<R: Robot>(
        &mut self,
        world: &mut World<R>,
        camera: &Camera,
    ) -> Result<Picture, RenderError> {
        let lookat = world.frame().point_to_world_m(&camera.lookat_cm);
        let cam = MjvCamera {
            lookat,
            distance: camera.distance_m,
            azimuth: camera.azimuth_deg,
            elevation: camera.elevation_deg,
            ..MjvCamera::default()
        };
        self.renderer.set_camera(cam);
        let fail = |e: mujoco_rs::renderer::RendererError| RenderError::Renderer(e.to_string());
        self.renderer.sync_data(world.data_mut()).map_err(fail)?;
        self.renderer.render().map_err(fail)?;
        let flat = self
            .renderer
            .rgb_flat()
            .ok_or_else(|| RenderError::Renderer("no RGB buffer".into()))?;
        // mujoco-rs has already flipped OpenGL's bottom-up rows.
        Ok(Picture {
            width: self.width,
            height: self.height,
            rgb: flat.to_vec(),
        })
    }
}
