//! `isoaccel compare`: the main job. A short run (`--quick`) of every experiment on the default
//! data set (`rm` 128³, iso 16), each into `OUT_DIR/NAME/`, then one table of the structures
//! side by side, written as `OUT_DIR/summary.csv` and `OUT_DIR/summary.json` and printed; then
//! the figures (`OUT_DIR/figures/`) and the results page `OUT_DIR/index.html`.
//!
//! Columns: LQ primary rays/s of the overview (median, no counters) and its ratio to
//! `treelet` and `reference`, HQ rays/s, nodes and cells per ray, bytes in core and on disk,
//! loading time (from a cold page cache until the overview is complete: the `loading`
//! experiment for the out-of-core structures, the traversal run's prepare plus first frame for
//! the others), build time, and the identical-hits check against `reference`.

use anyhow::{anyhow, Context, Result};
use serde::Serialize;
use structures::accel::Query;

use super::{mb, ratio, Ctx, ExperimentArgs};
use crate::CompareArgs;

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub structure: String,
    /// LQ primary rays/s in packets of 4×4 rays (the renderer's default).
    pub rays_per_second: f64,
    /// LQ primary rays/s one ray at a time.
    pub single_rays_per_second: f64,
    pub ratio_to_treelet: f64,
    pub ratio_to_reference: f64,
    pub hq_rays_per_second: f64,
    pub nodes_per_ray: f64,
    pub cells_per_ray: f64,
    pub mmu_requests_per_ray: f64,
    pub in_core_bytes: u64,
    pub disk_bytes: Option<u64>,
    pub build_seconds: f64,
    pub first_image_seconds: f64,
    pub loading_seconds: f64,
    pub identical_hits: String,
    pub identical_hits_passed: bool,
}

pub fn run(a: CompareArgs) -> Result<()> {
    let start = std::time::Instant::now();
    // Check the arguments before making anything.
    Query::new(&[a.iso]).map_err(|e| anyhow!("--iso: {e}"))?;
    structures::volume::check_dims([a.size as u64; 3], structures::VoxelType::U8)
        .map_err(|e| anyhow!("--size: {e}"))?;
    for s in &a.structures {
        crate::registry::check_name(s).context("--structures")?;
    }
    let args = ExperimentArgs {
        name: "compare".into(),
        size: Some(a.size),
        quick: true,
        out_dir: a.out_dir.clone(),
        image: Some(a.image),
        data: vec!["rm".into()],
        structures: a.structures.clone(),
        seed: 1,
        iso: Some(a.iso),
        views: vec!["overview".into()],
        memory: None,
        paper_layout: false,
        threads: a.threads.clone(),
    };
    // The other experiments at a small image (overall: both views).
    let small = ExperimentArgs {
        image: Some((a.image.0.min(160), a.image.1.min(120))),
        views: Vec::new(),
        ..args.clone()
    };
    let ooc_args = |args: &ExperimentArgs| ExperimentArgs {
        structures: if a.structures.is_empty() {
            super::out_of_core().iter().map(|s| s.to_string()).collect()
        } else {
            a.structures
                .iter()
                .filter(|s| super::out_of_core().contains(&s.as_str()))
                .cloned()
                .collect()
        },
        ..args.clone()
    };
    let traversal = super::traversal::run(&Ctx::new("traversal", &args)?)?;
    let loading_args = ooc_args(&args);
    // Loading at the full image: the time to complete the view the table's rays/s are of.
    let loading = if loading_args.structures.is_empty() {
        None
    } else {
        Some(super::loading::run(&Ctx::new("loading", &loading_args)?)?)
    };
    let memory = super::memory::run(&Ctx::new("memory", &small)?)?;
    if a.structures.is_empty() || a.structures.iter().any(|s| s == "treelet") {
        super::treelet_height::run(&Ctx::new("treelet-height", &small)?)?;
    }
    super::overall::run(&Ctx::new("overall", &small)?)?;
    super::iso_sweep::run(&Ctx::new("iso-sweep", &small)?)?;

    let mut rows: Vec<Row> = Vec::new();
    for r in &traversal.runs {
        let v = &r.views[0];
        let counters = v.counters.unwrap_or_default();
        let mem = memory.rows.iter().find(|m| m.structure == r.structure);
        let load = loading
            .as_ref()
            .and_then(|l| l.rows.iter().find(|l| l.structure == r.structure));
        rows.push(Row {
            structure: r.structure.clone(),
            rays_per_second: v.lq.rays_per_second,
            single_rays_per_second: v.lq_single.map_or(f64::NAN, |t| t.rays_per_second),
            ratio_to_treelet: f64::NAN,
            ratio_to_reference: f64::NAN,
            hq_rays_per_second: v.hq.map_or(f64::NAN, |t| t.rays_per_second),
            nodes_per_ray: counters.per_ray(counters.nodes),
            cells_per_ray: counters.per_ray(counters.cells),
            mmu_requests_per_ray: counters.per_ray(counters.mmu_requests),
            in_core_bytes: r.memory.structure_bytes + r.memory.voxel_bytes,
            disk_bytes: r.memory.disk_bytes.or(mem.and_then(|m| m.disk_bytes)),
            build_seconds: load
                .map(|l| l.build_seconds)
                .or(mem.map(|m| m.build_seconds))
                .unwrap_or(r.open_seconds),
            first_image_seconds: load.map_or(r.first_image_seconds, |l| l.first_image_seconds),
            loading_seconds: load.map_or(r.complete_seconds, |l| l.complete_seconds),
            identical_hits: r.identical_text(),
            identical_hits_passed: r.identical_passed(),
        });
    }
    let rate = |s: &str| {
        rows.iter()
            .find(|r| r.structure == s)
            .map_or(f64::NAN, |r| r.rays_per_second)
    };
    let (treelet, reference) = (rate("treelet"), rate("reference"));
    for r in &mut rows {
        r.ratio_to_treelet = ratio(r.rays_per_second, treelet);
        r.ratio_to_reference = ratio(r.rays_per_second, reference);
    }

    let provenance = harness::provenance::Provenance::collect();
    let csv_path = a.out_dir.join("summary.csv");
    crate::io::write_csv(&csv_path, &rows)?;
    let summary = serde_json::json!({
        "provenance": provenance,
        "data_set": "rm",
        "dims": [a.size, a.size, a.size],
        "seed": 1,
        "iso": a.iso,
        "image": a.image,
        "camera": "overview",
        "experiments": super::experiments(),
        "seconds": start.elapsed().as_secs_f64(),
        "rows": rows,
    });
    let json_path = a.out_dir.join("summary.json");
    crate::io::write_json(&json_path, &summary)?;
    println!();
    println!(
        "isoaccel compare — rm {}³ u8, iso {}, {}×{} LQ overview (quick runs of every experiment)",
        a.size, a.iso, a.image.0, a.image.1
    );
    println!("{}", provenance.machine_line());
    println!(
        "{:<10} {:>11} {:>11} {:>8} {:>11} {:>10} {:>10} {:>9} {:>9}  identical hits",
        "structure",
        "rays/s",
        "single r/s",
        "÷treelet",
        "HQ rays/s",
        "memory MB",
        "disk MB",
        "build s",
        "load s"
    );
    for r in &rows {
        println!(
            "{:<10} {:>11.0} {:>11.0} {:>8.2} {:>11.0} {:>10.2} {:>10} {:>9.3} {:>9.3}  {}",
            r.structure,
            r.rays_per_second,
            r.single_rays_per_second,
            r.ratio_to_treelet,
            r.hq_rays_per_second,
            mb(r.in_core_bytes),
            r.disk_bytes
                .map_or("-".to_string(), |b| format!("{:.2}", mb(b))),
            r.build_seconds,
            r.loading_seconds,
            r.identical_hits
        );
    }
    super::results_page(&a.out_dir)?;
    println!(
        "results in {} (index.html, the page to open; summary.csv, summary.json; traversal/, \
         loading/, memory/, treelet-height/, overall/, iso-sweep/, figures/); {:.1} s in all",
        a.out_dir.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
