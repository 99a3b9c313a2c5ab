//! The camera images of a dataset, rendered from the recorded states as the writer writes them.
//!
//! A frame costs about 20 control steps of physics (`vfaug bench render`), so with cameras the
//! rendering, not the simulation, sets a run's pace. It runs on as many threads as the run has
//! workers (`DatasetWriter::set_render_threads`): rendered on the coordinator's one thread, a
//! pool of any size ran at the in-process rate (stop 38: pool(2) 1.001 of in-process). The
//! threads render disjoint steps; the messages are written in step order afterwards, so the
//! file is the same for any thread count.

use crate::dataset::foxglove;
use crate::dataset::schema::{camera_frame, camera_topic};
use mcap::Writer;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use vfaug_protocol::layout::OBS_DIM;
use vfaug_protocol::{CameraConfig, Config, Observation, TaskConfig};
use vfaug_worker::render::{self, CameraId};

/// Steps rendered between writes: bounds the images held in memory (≈ 128 kB a step for both
/// cameras at 96 × 96 with depth) while giving each thread a run of steps to itself.
const BLOCK_STEPS: usize = 128;

/// The cameras a dataset records, their channels, and how many threads render them.
#[derive(Debug)]
pub(crate) struct Cameras {
    task: TaskConfig,
    cfg: CameraConfig,
    /// Per camera: its id, RGB channel, depth channel (empty when the cameras are off).
    pub(crate) channels: Vec<(CameraId, u16, Option<u16>)>,
    threads: usize,
}

/// One encoded image message: its channel and its bytes.
pub(crate) type ImageMessage = (u16, Vec<u8>);

impl Cameras {
    /// Adds the image schema and channels to `w` when `cfg.dataset.cameras` asks for them.
    pub(crate) fn add_channels<W: Write + Seek>(
        w: &mut Writer<W>,
        cfg: &Config,
    ) -> mcap::McapResult<Self> {
        let mut channels = Vec::new();
        if cfg.dataset.cameras.enabled {
            let none = BTreeMap::new();
            let img = w.add_schema(
                foxglove::RAW_IMAGE,
                "ros2msg",
                foxglove::raw_image_schema().as_bytes(),
            )?;
            for id in CameraId::ALL {
                let rgb = w.add_channel(img, &camera_topic(id, "rgb"), "cdr", &none)?;
                let depth = if cfg.dataset.cameras.depth {
                    Some(w.add_channel(img, &camera_topic(id, "depth"), "cdr", &none)?)
                } else {
                    None
                };
                channels.push((id, rgb, depth));
            }
        }
        Ok(Self {
            task: cfg.task.clone(),
            cfg: cfg.dataset.cameras.clone(),
            channels,
            threads: 1,
        })
    }

    /// The configured image size and depth.
    pub(crate) fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Renders on `n` threads (at least one).
    pub(crate) fn set_threads(&mut self, n: usize) {
        self.threads = n.max(1);
    }

    /// The episode's steps `0..len` in blocks, rendered one block at a time: equal lengths, so
    /// the last one does not leave threads idle.
    pub(crate) fn blocks(
        &self,
        len: usize,
    ) -> impl Iterator<Item = std::ops::Range<usize>> + use<> {
        let per = if self.channels.is_empty() {
            len.max(1)
        } else {
            len.div_ceil(len.div_ceil(BLOCK_STEPS).max(1)).max(1)
        };
        (0..len).step_by(per).map(move |a| a..(a + per).min(len))
    }

    /// The image messages of steps `first..first + block.len()` in the order they are written,
    /// step by step (empty when the cameras are off); `stamp(t)` is step t's time. Each thread
    /// renders a run of steps of its own.
    pub(crate) fn render(
        &self,
        block: &[[f32; OBS_DIM]],
        first: usize,
        stamp: impl Fn(usize) -> u64 + Sync,
    ) -> Vec<Vec<ImageMessage>> {
        if self.channels.is_empty() {
            return vec![Vec::new(); block.len()];
        }
        let stamp = &stamp;
        let run = |from: usize, steps: &[[f32; OBS_DIM]]| -> Vec<Vec<ImageMessage>> {
            steps
                .iter()
                .enumerate()
                .map(|(i, o)| self.step(&Observation::from_array(o), stamp(from + i)))
                .collect()
        };
        let threads = self.threads.min(block.len());
        if threads <= 1 {
            return run(first, block);
        }
        let per = block.len().div_ceil(threads);
        std::thread::scope(|s| {
            let handles: Vec<_> = block
                .chunks(per)
                .enumerate()
                .map(|(j, steps)| s.spawn(move || run(first + j * per, steps)))
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect()
        })
    }

    /// Both cameras' messages of one state at time `ts`.
    fn step(&self, o: &Observation, ts: u64) -> Vec<ImageMessage> {
        let c = &self.cfg;
        let mut out = Vec::with_capacity(2 * self.channels.len());
        for &(id, rgb_ch, depth_ch) in &self.channels {
            let f = render::render_camera(&self.task, o, id, c.width, c.height, c.depth);
            let frame_id = camera_frame(id);
            out.push((rgb_ch, foxglove::raw_rgb(ts, &frame_id, &f)));
            if let Some(d) = depth_ch {
                out.push((d, foxglove::raw_depth(ts, &frame_id, &f)));
            }
        }
        out
    }
}
