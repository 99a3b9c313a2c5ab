//! A LeRobot v3.0 dataset (`codebase_version` "v3.0"), the layout of `lerobot.datasets` 0.4:
//!
//! ```text
//! meta/info.json                                 features, fps, totals, path templates
//! meta/stats.json                                min, max, mean, std, count per feature
//! meta/tasks.parquet                             task_index, with the task text as the index
//! meta/episodes/chunk-000/file-000.parquet       one row per episode: length, tasks, frame
//!                                                range, data file, per-episode stats, and
//!                                                vfaug's source / demo_id / k
//! data/chunk-000/file-000.parquet                one row per frame: observation.state [17],
//!                                                action [5] (fixed-size float32 lists),
//!                                                timestamp, frame_index, episode_index, index,
//!                                                task_index
//! ```
//!
//! Data files roll over at LeRobot's 100 MB default, at episode boundaries (an episode lives in
//! one file); 1000 files a chunk directory. Parquet with Snappy, as LeRobot writes it.

use super::table::{OutDir, Table, action_names, observation_names};
use crate::Context;
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, ListArray, RecordBatch,
    StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::json;
use std::collections::BTreeMap;
use std::sync::Arc;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// LeRobot's dataset format version written here.
pub const CODEBASE_VERSION: &str = "v3.0";
/// The one task of every episode.
pub const TASK: &str = "Lift the cube off the table";
const CHUNKS_SIZE: usize = 1000;
const DATA_FILE_MB: u64 = 100;

fn chunk_file(file_no: usize) -> (i64, i64) {
    (
        (file_no / CHUNKS_SIZE) as i64,
        (file_no % CHUNKS_SIZE) as i64,
    )
}

fn chunk_path(dir: &str, file_no: usize) -> String {
    let (c, f) = chunk_file(file_no);
    format!("{dir}/chunk-{c:03}/file-{f:03}.parquet")
}

/// Per-element statistics of a feature over a set of rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Minimum per element.
    pub min: Vec<f64>,
    /// Maximum per element.
    pub max: Vec<f64>,
    /// Mean per element.
    pub mean: Vec<f64>,
    /// Population standard deviation per element (numpy's default).
    pub std: Vec<f64>,
    /// Rows.
    pub count: u64,
}

impl Stats {
    /// Statistics of `rows` rows of `dim` values each, given row by row.
    pub fn of(dim: usize, rows: impl Iterator<Item = impl AsRef<[f64]>>) -> Self {
        let mut min = vec![f64::INFINITY; dim];
        let mut max = vec![f64::NEG_INFINITY; dim];
        let mut sum = vec![0.0; dim];
        let mut sq = vec![0.0; dim];
        let mut count = 0u64;
        for r in rows {
            for (i, &v) in r.as_ref().iter().enumerate().take(dim) {
                min[i] = min[i].min(v);
                max[i] = max[i].max(v);
                sum[i] += v;
                sq[i] += v * v;
            }
            count += 1;
        }
        let n = count.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| (q / n - m * m).max(0.0).sqrt())
            .collect();
        if count == 0 {
            min.fill(0.0);
            max.fill(0.0);
        }
        Self {
            min,
            max,
            mean,
            std,
            count,
        }
    }

    fn json(&self) -> serde_json::Value {
        json!({"min": self.min, "max": self.max, "mean": self.mean, "std": self.std,
               "count": [self.count]})
    }
}

/// The scalar frame features in file order: name, dtype.
const SCALARS: [(&str, &str); 5] = [
    ("timestamp", "float32"),
    ("frame_index", "int64"),
    ("episode_index", "int64"),
    ("index", "int64"),
    ("task_index", "int64"),
];

/// The scalar columns of a table's frames, computed per frame (as f64 for the statistics).
struct Scalars<'a> {
    t: &'a Table,
}

impl Scalars<'_> {
    /// timestamp, frame_index, episode_index, index, task_index of global frame `i` in episode `e`.
    fn row(&self, e: usize, i: usize) -> [f64; 5] {
        let r = &self.t.episodes[e];
        let f = (i - r.from) as f64;
        [(f * self.t.dt) as f32 as f64, f, e as f64, i as f64, 0.0]
    }
}

fn feature_stats(t: &Table, eps: std::ops::Range<usize>) -> BTreeMap<String, Stats> {
    let (from, to) = if eps.is_empty() {
        (0, 0)
    } else {
        (
            t.episodes[eps.start].from,
            t.episodes[eps.end - 1].from + t.episodes[eps.end - 1].len,
        )
    };
    let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    let mut m = BTreeMap::new();
    m.insert(
        "observation.state".to_string(),
        Stats::of(
            OBS_DIM,
            t.state[from * OBS_DIM..to * OBS_DIM]
                .chunks_exact(OBS_DIM)
                .map(f64s),
        ),
    );
    m.insert(
        "action".to_string(),
        Stats::of(
            ACTION_DIM,
            t.action[from * ACTION_DIM..to * ACTION_DIM]
                .chunks_exact(ACTION_DIM)
                .map(f64s),
        ),
    );
    let s = Scalars { t };
    let rows: Vec<[f64; 5]> = eps
        .clone()
        .flat_map(|e| {
            let r = &t.episodes[e];
            (r.from..r.from + r.len).map(move |i| (e, i))
        })
        .map(|(e, i)| s.row(e, i))
        .collect();
    for (j, (name, _)) in SCALARS.iter().enumerate() {
        m.insert(name.to_string(), Stats::of(1, rows.iter().map(|r| [r[j]])));
    }
    m
}

fn float_list(values: &[f32], dim: usize) -> crate::Result<ArrayRef> {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Ok(Arc::new(FixedSizeListArray::try_new(
        item,
        dim as i32,
        Arc::new(Float32Array::from(values.to_vec())),
        None,
    )?))
}

/// Arrow type of a Hugging Face `datasets.Image` column: PNG bytes and an (unused) path.
fn image_type() -> DataType {
    DataType::Struct(
        vec![
            Field::new("bytes", DataType::Binary, true),
            Field::new("path", DataType::Utf8, true),
        ]
        .into(),
    )
}

/// PNG encoding of one RGB frame.
pub fn png_rgb(w: u32, h: u32, rgb: &[u8]) -> crate::Result<Vec<u8>> {
    let mut buf = Vec::new();
    {
        let mut e = png::Encoder::new(&mut buf, w, h);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut wr = e.write_header()?;
        wr.write_image_data(rgb)?;
        wr.finish()?;
    }
    Ok(buf)
}

/// The RGB cameras of a table, with every frame as PNG.
struct Images {
    keys: Vec<String>,
    shapes: Vec<(u32, u32)>,
    /// `pngs[camera][frame]`
    pngs: Vec<Vec<Vec<u8>>>,
}

impl Images {
    fn of(t: &Table) -> crate::Result<Self> {
        let mut s = Self {
            keys: Vec::new(),
            shapes: Vec::new(),
            pngs: Vec::new(),
        };
        for c in t.cameras.iter().filter(|c| !c.depth) {
            s.keys.push(format!("observation.images.{}", c.camera));
            s.shapes.push((c.height, c.width));
            s.pngs.push(
                c.data
                    .chunks_exact(c.frame_bytes())
                    .map(|f| png_rgb(c.width, c.height, f))
                    .collect::<crate::Result<_>>()?,
            );
        }
        Ok(s)
    }
}

fn frame_schema(images: &Images) -> Arc<Schema> {
    let list = |n: usize| {
        DataType::FixedSizeList(
            Arc::new(Field::new("item", DataType::Float32, true)),
            n as i32,
        )
    };
    let mut fields = vec![
        Field::new("observation.state", list(OBS_DIM), false),
        Field::new("action", list(ACTION_DIM), false),
        Field::new("timestamp", DataType::Float32, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("index", DataType::Int64, false),
        Field::new("task_index", DataType::Int64, false),
    ];
    for k in &images.keys {
        fields.push(Field::new(k, image_type(), false));
    }
    Arc::new(Schema::new(fields))
}

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("vfaug {}", env!("CARGO_PKG_VERSION")))
        .build()
}

fn write_parquet(out: &OutDir, rel: &str, batches: &[RecordBatch]) -> crate::Result<()> {
    let path = out.file(rel)?;
    let schema = batches.first().context("no batch")?.schema();
    let file = std::fs::File::create(&path).with_context(|| format!("creating {rel}"))?;
    let mut w = ArrowWriter::try_new(file, schema, Some(props()))
        .with_context(|| format!("writing {rel}"))?;
    for b in batches {
        w.write(b).with_context(|| format!("writing {rel}"))?;
    }
    w.close().with_context(|| format!("closing {rel}"))?;
    Ok(())
}

/// The frames of episodes `eps` as one record batch.
fn frames_batch(
    t: &Table,
    images: &Images,
    eps: std::ops::Range<usize>,
) -> crate::Result<RecordBatch> {
    let s = Scalars { t };
    let (from, to) = (
        t.episodes[eps.start].from,
        t.episodes[eps.end - 1].from + t.episodes[eps.end - 1].len,
    );
    let mut ts = Vec::with_capacity(to - from);
    let mut cols: [Vec<i64>; 4] = Default::default();
    for e in eps {
        let r = &t.episodes[e];
        for i in r.from..r.from + r.len {
            let row = s.row(e, i);
            ts.push(row[0] as f32);
            for j in 0..4 {
                cols[j].push(row[j + 1] as i64);
            }
        }
    }
    let [fi, ei, ii, ti] = cols;
    let mut arrays: Vec<ArrayRef> = vec![
        float_list(&t.state[from * OBS_DIM..to * OBS_DIM], OBS_DIM)?,
        float_list(&t.action[from * ACTION_DIM..to * ACTION_DIM], ACTION_DIM)?,
        Arc::new(Float32Array::from(ts)),
        Arc::new(Int64Array::from(fi)),
        Arc::new(Int64Array::from(ei)),
        Arc::new(Int64Array::from(ii)),
        Arc::new(Int64Array::from(ti)),
    ];
    for pngs in &images.pngs {
        let bytes = BinaryArray::from_iter_values(pngs[from..to].iter());
        let paths = StringArray::from(vec![None::<&str>; to - from]);
        let DataType::Struct(fields) = image_type() else {
            unreachable!("image_type is a struct")
        };
        arrays.push(Arc::new(StructArray::try_new(
            fields,
            vec![Arc::new(bytes), Arc::new(paths)],
            None,
        )?));
    }
    Ok(RecordBatch::try_new(frame_schema(images), arrays)?)
}

/// Estimated parquet bytes of a frame, for the file rollover.
fn frame_bytes() -> u64 {
    4 * (OBS_DIM + ACTION_DIM) as u64 + 4 + 8 * 4
}

fn f64_list(rows: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
    for r in rows {
        b.values().append_slice(r);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn i64_list(rows: &[i64]) -> ArrayRef {
    let mut b = ListBuilder::new(arrow_array::builder::Int64Builder::new());
    for r in rows {
        b.values().append_value(*r);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn tasks_list(n: usize) -> ListArray {
    let mut b = ListBuilder::new(StringBuilder::new());
    for _ in 0..n {
        b.values().append_value(TASK);
        b.append(true);
    }
    b.finish()
}

fn info(t: &Table, images: &Images, files: usize) -> serde_json::Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let mut features = serde_json::Map::new();
    features.insert(
        "observation.state".into(),
        json!({"dtype": "float32", "shape": [OBS_DIM], "names": observation_names()}),
    );
    features.insert(
        "action".into(),
        json!({"dtype": "float32", "shape": [ACTION_DIM], "names": action_names()}),
    );
    for (name, dtype) in SCALARS {
        features.insert(name.into(), scalar(dtype));
    }
    for (k, (h, w)) in images.keys.iter().zip(&images.shapes) {
        features.insert(
            k.clone(),
            json!({"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]}),
        );
    }
    let m = &t.metadata;
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "vfaug_parallel_jaw_gripper",
        "total_episodes": t.episodes.len(),
        "total_frames": t.frames(),
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": 500,
        "fps": t.fps(),
        "splits": {"train": format!("0:{}", t.episodes.len())},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
        "vfaug": {
            "dataset_version": m.get("dataset_version"),
            "layout_version": m.get("layout_version"),
            "seed": m.get("seed"),
            "config_sha256": m.get("config_sha256"),
            "data_files": files,
        },
    })
}

/// `meta/tasks.parquet`: pandas reads it back with the task text as the index, as LeRobot
/// expects (`pandas` schema metadata naming `task` the index column).
fn tasks_batch() -> crate::Result<RecordBatch> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}],
        "creator": {"library": "vfaug", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, false),
        Field::new("task", DataType::Utf8, false),
    ])
    .with_metadata(std::collections::HashMap::from([(
        "pandas".to_string(),
        pandas.to_string(),
    )]));
    Ok(RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from(vec![0i64])),
            Arc::new(StringArray::from(vec![TASK])),
        ],
    )?)
}

/// Writes the LeRobot v3.0 dataset of `t` into `out`.
pub fn write(t: &Table, out: &OutDir) -> crate::Result<()> {
    // Episodes → data files, rolling over at the size limit on episode boundaries.
    let images = Images::of(t)?;
    let mut files: Vec<std::ops::Range<usize>> = Vec::new();
    let mut start = 0;
    let mut bytes = 0u64;
    for (e, r) in t.episodes.iter().enumerate() {
        let png: usize = images
            .pngs
            .iter()
            .flat_map(|p| &p[r.from..r.from + r.len])
            .map(Vec::len)
            .sum();
        let b = r.len as u64 * frame_bytes() + png as u64;
        if e > start && bytes + b > DATA_FILE_MB << 20 {
            files.push(start..e);
            start = e;
            bytes = 0;
        }
        bytes += b;
    }
    if start < t.episodes.len() {
        files.push(start..t.episodes.len());
    }
    let mut file_of = vec![0usize; t.episodes.len()];
    for (f, eps) in files.iter().enumerate() {
        for e in eps.clone() {
            file_of[e] = f;
        }
        write_parquet(
            out,
            &chunk_path("data", f),
            &[frames_batch(t, &images, eps.clone())?],
        )?;
    }

    // Episode metadata, with per-episode statistics flattened as LeRobot does (`stats/<f>/<s>`).
    let n = t.episodes.len();
    let per_ep: Vec<BTreeMap<String, Stats>> = (0..n).map(|e| feature_stats(t, e..e + 1)).collect();
    let i64col = |f: &dyn Fn(usize) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from((0..n).map(f).collect::<Vec<_>>()))
    };
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, false),
        Field::new(
            "tasks",
            DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
            false,
        ),
        Field::new("length", DataType::Int64, false),
        Field::new("dataset_from_index", DataType::Int64, false),
        Field::new("dataset_to_index", DataType::Int64, false),
        Field::new("data/chunk_index", DataType::Int64, false),
        Field::new("data/file_index", DataType::Int64, false),
        Field::new("meta/episodes/chunk_index", DataType::Int64, false),
        Field::new("meta/episodes/file_index", DataType::Int64, false),
        Field::new("source", DataType::Utf8, false),
        Field::new("demo_id", DataType::Int64, false),
        Field::new("k", DataType::Int64, false),
    ];
    let mut cols: Vec<ArrayRef> = vec![
        i64col(&|e| e as i64),
        Arc::new(tasks_list(n)),
        i64col(&|e| t.episodes[e].len as i64),
        i64col(&|e| t.episodes[e].from as i64),
        i64col(&|e| (t.episodes[e].from + t.episodes[e].len) as i64),
        i64col(&|e| chunk_file(file_of[e]).0),
        i64col(&|e| chunk_file(file_of[e]).1),
        i64col(&|_| 0),
        i64col(&|_| 0),
        Arc::new(StringArray::from(
            t.episodes.iter().map(|r| r.source).collect::<Vec<_>>(),
        )),
        i64col(&|e| t.episodes[e].demo_id as i64),
        i64col(&|e| t.episodes[e].k as i64),
    ];
    let list_f64 = DataType::List(Arc::new(Field::new("item", DataType::Float64, true)));
    let list_i64 = DataType::List(Arc::new(Field::new("item", DataType::Int64, true)));
    if let Some(first) = per_ep.first() {
        for feat in first.keys() {
            for stat in ["min", "max", "mean", "std"] {
                fields.push(Field::new(
                    format!("stats/{feat}/{stat}"),
                    list_f64.clone(),
                    false,
                ));
                let rows: Vec<Vec<f64>> = per_ep
                    .iter()
                    .map(|m| {
                        let s = &m[feat];
                        match stat {
                            "min" => s.min.clone(),
                            "max" => s.max.clone(),
                            "mean" => s.mean.clone(),
                            _ => s.std.clone(),
                        }
                    })
                    .collect();
                cols.push(f64_list(&rows));
            }
            fields.push(Field::new(
                format!("stats/{feat}/count"),
                list_i64.clone(),
                false,
            ));
            cols.push(i64_list(
                &per_ep
                    .iter()
                    .map(|m| m[feat].count as i64)
                    .collect::<Vec<_>>(),
            ));
        }
    }
    if n > 0 {
        let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)?;
        write_parquet(out, &chunk_path("meta/episodes", 0), &[batch])?;
    }
    write_parquet(out, "meta/tasks.parquet", &[tasks_batch()?])?;

    let mut stats: serde_json::Map<String, serde_json::Value> = feature_stats(t, 0..n)
        .into_iter()
        .map(|(k, s)| (k, s.json()))
        .collect();
    // Image statistics as LeRobot keeps them: per channel, over pixels scaled to [0, 1], shaped
    // (3, 1, 1).
    for c in t.cameras.iter().filter(|c| !c.depth) {
        let s = Stats::of(
            3,
            c.data
                .chunks_exact(3)
                .map(|p| p.iter().map(|&v| v as f64 / 255.0).collect::<Vec<_>>()),
        );
        let nest = |v: &[f64]| v.iter().map(|x| json!([[x]])).collect::<Vec<_>>();
        stats.insert(
            format!("observation.images.{}", c.camera),
            json!({"min": nest(&s.min), "max": nest(&s.max), "mean": nest(&s.mean),
                   "std": nest(&s.std), "count": [t.frames()]}),
        );
    }
    out.write(
        "meta/stats.json",
        serde_json::to_string_pretty(&stats)?.as_bytes(),
    )?;
    out.write(
        "meta/info.json",
        serde_json::to_string_pretty(&info(t, &images, files.len()))?.as_bytes(),
    )?;
    Ok(())
}
