//! The camera images of a dataset, rendered from the recorded states as the writer writes them.
//!
//! A frame costs about 20 control steps of physics (`vfaug bench render`), so with cameras the
//! rendering, not the simulation, sets a run's pace. It runs on as many threads as the run has
//! workers (`DatasetWriter::set_render_threads`): rendered on the coordinator's one thread, a
//! pool of any size ran at the in-process rate (stop 38: pool(2) 1.001 of in-process). The
//! threads render disjoint steps; the messages are written in step order afterwards, so the
//! file is the same for any thread count. Compressing and hashing the file (LZ4, its checksum,
//! SHA-256: a tenth of the work in-process) stays on the writer's one thread.

use crate::dataset::foxglove;
use crate::dataset::schema::{camera_frame, camera_topic};
use mcap::Writer;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use vfaug_protocol::layout::OBS_DIM;
use vfaug_protocol::{CameraConfig, Config, Observation, TaskConfig};
use vfaug_worker::render::{self, CameraId};

/// Steps rendered before they are written, at most: an episode of the default task is one block.
/// Rendering the next block while writing this one was tried: it was no faster (stop 38,
/// `docs/generation-speed.md`).
const BLOCK_STEPS: usize = 128;
/// The images of a block held in memory, at most: 128 steps at 96 × 96 with depth are 17 MB,
/// one step at 1024 × 1024 is 15 MB.
const BLOCK_BYTES: usize = 64 << 20;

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
            let c = &self.cfg;
            // RGB (3 bytes) and depth (4) a pixel, per camera.
            let px = (c.width * c.height) as usize * self.channels.len();
            let step_bytes = px * if c.depth { 7 } else { 3 };
            let most = (BLOCK_BYTES / step_bytes.max(1)).clamp(self.threads, BLOCK_STEPS);
            len.div_ceil(len.div_ceil(most).max(1)).max(1)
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
        let one = |i: usize| self.step(&Observation::from_array(&block[i]), stamp(first + i));
        let threads = self.threads.min(block.len());
        if threads <= 1 {
            return (0..block.len()).map(one).collect();
        }
        // Each thread takes the next step not yet taken, not a fixed share: the threads run
        // beside the writer and the workers, so the scheduler slows them unevenly, and with
        // fixed shares a block waits for the slowest while a core idles.
        let next = AtomicUsize::new(0);
        let mut done: Vec<(usize, Vec<ImageMessage>)> = std::thread::scope(|s| {
            let take = || {
                let mut mine = Vec::new();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= block.len() {
                        return mine;
                    }
                    mine.push((i, one(i)));
                }
            };
            let handles: Vec<_> = (0..threads).map(|_| s.spawn(take)).collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect()
        });
        done.sort_unstable_by_key(|(i, _)| *i);
        done.into_iter().map(|(_, m)| m).collect()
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
