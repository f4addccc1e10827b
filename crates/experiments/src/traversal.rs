//! `espelho traversal-report`: the traversal study's tables and plots, made from the
//! JSON files of `espelho bench` runs, one per scene (`scripts/traversal-study.sh`
//! makes them and then this). Each pass's bare-loop rate at the most threads is
//! plotted against the scene's triangle count, a curve per backend, and so is each
//! build's time; the tables replace the generated section of the study's Markdown.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use crate::plot;

/// `espelho traversal-report`.
#[derive(clap::Args, Debug)]
pub struct TraversalArgs {
    /// `espelho bench --json` files, one per scene; each is labelled by its file name.
    #[arg(required = true)]
    pub benches: Vec<PathBuf>,
    /// Directory for the plots (`traversal-*.svg`).
    #[arg(long, default_value = "docs")]
    pub out: PathBuf,
    /// Markdown file whose section between `<!-- begin generated -->` and
    /// `<!-- end generated -->` is replaced by the tables.
    #[arg(long)]
    pub doc: Option<PathBuf>,
}

const BEGIN: &str = "<!-- begin generated -->";
const END: &str = "<!-- end generated -->";

/// The passes `bench` times, with the plot each gets.
const PASSES: [(&str, &str, &str); 3] = [
    ("first pass (visibility)", "traversal-visibility.svg", "first-pass visibility rays (occlusion)"),
    ("view pass (closest hit)", "traversal-closest.svg", "view-pass camera rays (closest hit)"),
    (
        "path tracer (bounces)",
        "traversal-bounces.svg",
        "path-tracer rays (closest hit and shadow, a wave of paths per call)",
    ),
];

/// One bench run: its scene and what it measured.
struct Run {
    label: String,
    elements: f64,
    machine: String,
    /// (backend, pass, threads) → the row.
    rows: BTreeMap<(String, String, u64), Value>,
    /// backend → (seconds, bytes).
    builds: BTreeMap<String, (f64, f64)>,
    /// The host kernel's scaling to the most threads (`host_kernel`; none in older
    /// benches, or at one thread).
    host_scaling: Option<f64>,
    /// How each backend's first-pass scaling splits (`first_pass_scaling_split`;
    /// small scenes, and none in older benches).
    split: Vec<Value>,
}

fn read(path: &Path) -> Result<Run, String> {
    let at = |what: &str| format!("{}: {what}", path.display());
    let text = std::fs::read_to_string(path).map_err(|e| at(&format!("cannot read: {e}")))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| at(&format!("not JSON: {e}")))?;
    let number = |v: &Value, key: &str| v[key].as_f64().ok_or_else(|| at(&format!("expected a number at `{key}`")));
    let string = |v: &Value, key: &str| {
        v[key].as_str().map(str::to_string).ok_or_else(|| at(&format!("expected a string at `{key}`")))
    };
    let mut rows = BTreeMap::new();
    for row in v["rows"].as_array().ok_or_else(|| at("expected an array at `rows` (is it `bench --json`?)"))? {
        let threads = row["threads"].as_u64().ok_or_else(|| at("expected an integer at `rows[].threads`"))?;
        rows.insert((string(row, "backend")?, string(row, "pass")?, threads), row.clone());
    }
    let mut builds = BTreeMap::new();
    for b in v["builds"].as_array().ok_or_else(|| at("expected an array at `builds`"))? {
        builds.insert(string(b, "backend")?, (number(b, "seconds")?, number(b, "memory_bytes")?));
    }
    let host_scaling = v["host_kernel"]
        .as_array()
        .and_then(|rows| rows.last())
        .filter(|row| row["threads"].as_u64().is_some_and(|t| t > 1))
        .and_then(|row| row["scaling"].as_f64());
    let split = v["first_pass_scaling_split"].as_array().cloned().unwrap_or_default();
    Ok(Run {
        label: path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned()),
        elements: number(&v, "elements")?,
        machine: string(&v, "machine")?,
        rows,
        builds,
        host_scaling,
        split,
    })
}

/// The backends of every run, in the order they first appear.
fn backends(runs: &[Run]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for run in runs {
        for (backend, _, _) in run.rows.keys() {
            if !names.contains(backend) {
                names.push(backend.clone());
            }
        }
    }
    // `rows` is sorted by name; Embree's one-ray form first reads best.
    names.sort_by_key(|n| (n != "embree", n.clone()));
    names
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// Whether a backend's build is its own: Embree's packet and stream forms build what
/// `embree` builds, so the build plot and table leave them out.
fn own_build(backend: &str) -> bool {
    !backend.starts_with("embree-")
}

/// The most threads a run timed.
fn most_threads(run: &Run) -> u64 {
    run.rows.keys().map(|k| k.2).max().unwrap_or(1)
}

/// A row's number at `key`.
fn field(row: &Value, key: &str) -> f64 {
    row[key].as_f64().unwrap_or(f64::NAN)
}

fn plot_against_triangles(
    path: &Path,
    title: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), String> {
    let x = plot::extent(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)));
    let y = plot::extent(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)));
    let spec = plot::LogLog {
        title: title.to_string(),
        size: (760, 500),
        x_range: x,
        y_range: y,
        x_desc: "triangles (elements of the mesh)",
        y_desc,
        y_label_area: 60,
        x_format: &|v| format!("{v:.0}"),
        y_format: &|v| format!("{}", (v * 1e3).round() / 1e3),
    };
    plot::log_log_svg(path, &spec, |chart| {
        for (k, (name, points)) in series.iter().enumerate() {
            if !points.is_empty() {
                plot::curve(chart, points, COLOURS[k % COLOURS.len()], name, 4)?;
            }
        }
        Ok(())
    })
}

/// The Markdown tables of every run.
fn tables(runs: &[Run], backends: &[String]) -> String {
    let mut md = String::new();
    let threads = runs.iter().map(most_threads).max().unwrap_or(1);
    md.push_str(&format!("| scene | triangles | machine | host kernel at {threads} threads |\n|---|---:|---|---:|\n"));
    for run in runs {
        let host = run.host_scaling.map_or_else(|| "—".to_string(), |s| format!("{s:.2}×"));
        md.push_str(&format!("| {} | {:.0} | {} | {host} |\n", run.label, run.elements, run.machine));
    }
    if runs.iter().any(|run| run.host_scaling.is_some()) {
        md.push_str(
            "\nThe host kernel is a register-only loop of multiply-adds run on every thread at once, timed in \
         every round beside the passes: its scaling is what the host's cores give together to work that \
         only computes, 2.00× on two cores that do not slow each other.\n",
        );
    }
    for (pass, svg, title) in PASSES {
        md.push_str(&format!(
            "\n**{title}**, bare loop at {threads} threads, Mrays/s (in brackets: against `embree`):\n\n![{title}]({svg})\n\n| scene |"
        ));
        for b in backends {
            md.push_str(&format!(" {b} |"));
        }
        md.push_str("\n|---|");
        md.push_str(&"---:|".repeat(backends.len()));
        md.push('\n');
        for run in runs {
            let t = most_threads(run);
            let rate =
                |b: &str| run.rows.get(&(b.to_string(), pass.to_string(), t)).map(|r| field(r, "bare_rays_per_second"));
            let base = rate("embree");
            md.push_str(&format!("| {} |", run.label));
            for b in backends {
                match (rate(b), base) {
                    (Some(r), Some(e)) if b != "embree" => md.push_str(&format!(" {:.2} ({:.2}) |", r / 1e6, r / e)),
                    (Some(r), _) => md.push_str(&format!(" {:.2} |", r / 1e6)),
                    (None, _) => md.push_str(" — |"),
                }
            }
            md.push('\n');
        }
    }
    md.push_str(
        "\n**Builds**: seconds, and MiB the backend holds for the mesh:\n\n![builds](traversal-build.svg)\n\n| scene |",
    );
    let built: Vec<&String> =
        backends.iter().filter(|b| own_build(b) && runs.iter().any(|r| r.builds.contains_key(*b))).collect();
    for b in &built {
        md.push_str(&format!(" {b} |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---:|".repeat(built.len()));
    md.push('\n');
    for run in runs {
        md.push_str(&format!("| {} |", run.label));
        for b in &built {
            match run.builds.get(*b) {
                Some((s, bytes)) => md.push_str(&format!(" {s:.3} s, {:.1} MiB |", bytes / 1048576.0)),
                None => md.push_str(" — |"),
            }
        }
        md.push('\n');
    }
    md.push_str(&format!(
        "\n**The renderer against the bare loop** at {threads} threads: the whole pass's rate over the bare \
         loop's, the rate inside the pass's ray-casting calls over the bare loop's, and the share of the \
         pass's time spent in those calls; then the pass's scaling from 1 thread to {threads}, the median \
         over the rounds of each round's pair of runs, and the same of the bare loop, the host's own.\n\n\
         | scene | backend | pass | rays/call | pass / bare | calls / bare | time in calls | scaling | bare scaling |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|\n"
    ));
    for run in runs {
        let t = most_threads(run);
        for b in backends {
            for (pass, _, _) in PASSES {
                let (Some(row), Some(one)) =
                    (run.rows.get(&(b.clone(), pass.to_string(), t)), run.rows.get(&(b.clone(), pass.to_string(), 1)))
                else {
                    continue;
                };
                // Benches before the paired rounds: the best rates' ratio, and no bare figure.
                let (scaling, bare) = match (row["scaling"].as_f64(), row["bare_scaling"].as_f64()) {
                    (Some(s), Some(b)) => (format!("{s:.2}×"), format!("{b:.2}×")),
                    _ => (
                        format!(
                            "{:.2}×",
                            field(row, "renderer_rays_per_second") / field(one, "renderer_rays_per_second")
                        ),
                        "—".to_string(),
                    ),
                };
                md.push_str(&format!(
                    "| {} | {b} | {pass} | {:.1} | {:.2} | {:.2} | {:.0}% | {scaling} | {bare} |\n",
                    run.label,
                    field(row, "rays_per_batch"),
                    field(row, "ratio"),
                    field(row, "in_calls_ratio"),
                    100.0 * field(row, "share_in_calls"),
                ));
            }
        }
    }
    let split: Vec<(&Run, &Value)> = runs.iter().flat_map(|run| run.split.iter().map(move |row| (run, row))).collect();
    if !split.is_empty() {
        md.push_str(
            "\n**The first pass's scaling by where it goes** (scenes whose shots each run in one parallel \
             region): the solve's scaling from the medians of its steps; the share of the solve outside the \
             shots' regions (steps on one thread); the share of the regions' thread time no worker worked; \
             the regions' work over the same work at one thread, and the host kernel's time likewise; and what \
             the solve would scale by were that work as fast as at one thread.\n\n\
             | scene | backend | threads | scaling | outside the regions | regions idle | regions' work over 1 thread's \
             | host kernel over 1 thread's | at 1 thread's speed |\n\
             |---|---|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        for (run, row) in split {
            md.push_str(&format!(
                "| {} | {} | {} | {:.2}× | {:.1}% | {:.1}% | {:.3} | {:.3} | {:.2}× |\n",
                run.label,
                row["backend"].as_str().unwrap_or("?"),
                row["threads"].as_u64().unwrap_or(0),
                field(row, "scaling"),
                100.0 * field(row, "outside_share"),
                100.0 * field(row, "idle_share"),
                field(row, "work_ratio"),
                field(row, "host_kernel_ratio"),
                field(row, "scaling_at_one_thread_speed"),
            ));
        }
    }
    md
}

/// Runs `espelho traversal-report`.
pub fn run(args: &TraversalArgs) -> Result<(), String> {
    let mut runs = args.benches.iter().map(|p| read(p)).collect::<Result<Vec<_>, _>>()?;
    runs.sort_by(|a, b| a.elements.total_cmp(&b.elements));
    let backends = backends(&runs);
    // Read the document before anything is written, so that a bad one leaves no plots changed.
    let doc = match &args.doc {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
            let (Some(begin), Some(end)) = (text.find(BEGIN), text.find(END)) else {
                return Err(format!("{}: expected the markers `{BEGIN}` and `{END}`", path.display()));
            };
            if end < begin {
                return Err(format!("{}: `{END}` comes before `{BEGIN}`", path.display()));
            }
            Some((path, text, begin, end))
        }
        None => None,
    };
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: cannot create: {e}", args.out.display()))?;
    for (pass, svg, title) in PASSES {
        let series: Vec<(String, Vec<(f64, f64)>)> = backends
            .iter()
            .map(|b| {
                let points = runs
                    .iter()
                    .filter_map(|run| {
                        let row = run.rows.get(&(b.clone(), pass.to_string(), most_threads(run)))?;
                        Some((run.elements, field(row, "bare_rays_per_second") / 1e6))
                    })
                    .collect();
                (b.clone(), points)
            })
            .collect();
        plot_against_triangles(&args.out.join(svg), title, "Mrays/s, bare loop, every core", &series)?;
    }
    let builds: Vec<(String, Vec<(f64, f64)>)> = backends
        .iter()
        .filter(|b| own_build(b) && runs.iter().any(|r| r.builds.contains_key(*b)))
        .map(|b| (b.clone(), runs.iter().filter_map(|r| Some((r.elements, r.builds.get(b)?.0))).collect()))
        .collect();
    plot_against_triangles(&args.out.join("traversal-build.svg"), "BVH build", "seconds", &builds)?;
    let md = tables(&runs, &backends);
    match doc {
        Some((path, text, begin, end)) => {
            let updated = format!("{}{BEGIN}\n\n{md}\n{}", &text[..begin], &text[end..]);
            let temp = path.with_extension("md.tmp");
            std::fs::write(&temp, updated).map_err(|e| format!("{}: cannot write: {e}", temp.display()))?;
            std::fs::rename(&temp, path).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
            eprintln!("wrote {} and its plots in {}", path.display(), args.out.display());
        }
        None => println!("{md}"),
    }
    Ok(())
}
