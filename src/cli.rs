//! The command line: `penumbra render SCENE` renders headless to PNG, EXR or PFM with a
//! progress bar and optional JSON statistics; `penumbra chart SCENE` charts error against
//! time for each sampler ([`crate::chart`]); `penumbra view [SCENE]` (the default, with the
//! `gui` feature) opens the previewer on the bundled demo or the given scene.
//!
//! Exit status: 0 on success, 2 for bad input (scene file, flags, image size, a render over
//! the memory limit), 1 when an output cannot be written (checked before rendering where
//! it can be), 130 / 143 after SIGINT / SIGTERM (no temporary file left, old outputs kept).

use crate::chart;
use crate::files::write_output;
use crate::film_file::{self, Header};
use crate::integrator::GlossyLights;
use crate::light::LightSampling;
use crate::memory::{Estimate, Limit};
use crate::output::{read_snapshot, write_image, Image, ImageFormat, Provenance, Snapshot};
use crate::ranges::Count;
use crate::render::{RenderSession, SessionStats};
use crate::sampling::SamplerKind;
use crate::scene::{self, RenderSettings};
use crate::settings::Settings;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// penumbra: a progressive distribution ray tracer.
#[derive(Parser, Debug)]
#[command(name = "penumbra", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// The scene the previewer opens when none is named.
pub const DEMO_SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/demo.toml");

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene file headless to an image.
    Render(RenderArgs),
    /// Chart error against time and samples for each sampler, against a reference image.
    Chart(ChartArgs),
    /// Sum film files of one render's pass ranges into its image, exactly.
    Merge(MergeArgs),
    /// Render on a Slurm cluster: a job array of pass ranges, then a merge job.
    Slurm(SlurmArgs),
    /// Open the interactive previewer (the default command).
    #[cfg(feature = "gui")]
    View(ViewArgs),
}

#[cfg(feature = "gui")]
#[derive(clap::Args, Debug, Default)]
struct ViewArgs {
    /// The scene file to open (default: the bundled demo).
    scene: Option<PathBuf>,
    /// Render this many passes, save the image to --snapshot, and exit.
    #[arg(long, requires = "snapshot", value_parser = clap::value_parser!(u32).range(Count::SAMPLES.flag_range()))]
    snapshot_after: Option<u32>,
    /// Where --snapshot-after saves the image (PNG).
    #[arg(long, requires = "snapshot_after")]
    snapshot: Option<PathBuf>,
    /// Worker threads (default: one per core), at most 256.
    #[arg(long, value_parser = clap::value_parser!(u16).range(Count::THREADS.flag_range()))]
    threads: Option<u16>,
}

#[derive(clap::Args, Debug)]
struct RenderArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// Output image; the extension picks the format: .png (8-bit sRGB), .exr or .pfm
    /// (linear float). Default: the scene's name with .png, in the current directory.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Samples per pixel (overrides [render] samples).
    #[arg(long, value_parser = clap::value_parser!(u32).range(Count::SAMPLES.flag_range()))]
    samples: Option<u32>,
    /// Sample pattern (overrides [render] sampler).
    #[arg(long, value_parser = sampler_name)]
    sampler: Option<SamplerKind>,
    /// Random seed (overrides [render] seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Sample adaptively (sets [render] adaptive = true): after a first pass of 8 samples
    /// a pixel, each pixel takes as many samples a pass as its noise asks, from 1 in 4
    /// passes (1 in 16 where it has shown none) up to 64 a pass.
    #[arg(long)]
    adaptive: bool,
    /// Make no error estimate (sets [render] error_estimate = false): every pass follows
    /// one pattern of the whole target, which lowers the error at edges for the same
    /// samples; the report and --stats-json then carry no estimate.
    #[arg(long, conflicts_with = "adaptive")]
    no_estimate: bool,
    /// Worker threads (default: one per core), at most 256.
    #[arg(long, value_parser = clap::value_parser!(u16).range(Count::THREADS.flag_range()))]
    threads: Option<u16>,
    /// Refuse, before rendering, a render whose memory estimate is over this size (4G,
    /// 512M, bytes). The address-space and cgroup limits and the machine's memory always
    /// count.
    #[arg(long, value_parser = crate::memory::parse_size)]
    max_memory: Option<u64>,
    /// Image width in pixels (overrides [render] width).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    width: Option<u32>,
    /// Image height in pixels (overrides [render] height).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,
    /// Write {"width","height","passes","rays","seconds","rays_per_second",...} here.
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// Use the settings stored in a PNG that penumbra saved (a previewer snapshot), to
    /// reproduce it; flags given here still override them.
    #[arg(long)]
    settings_from: Option<PathBuf>,
    /// Render only passes A to B-1 of the target's pattern (`A..B`): one part of a render
    /// split over machines, to be summed by `penumbra merge`.
    #[arg(long, value_parser = pass_range, conflicts_with = "part")]
    passes: Option<Range<u32>>,
    /// Render share K (0-based) of N even shares of the passes (`K/N`), as a Slurm array
    /// task or a Kubernetes indexed job numbers its tasks.
    #[arg(long, value_parser = part_of)]
    part: Option<(u32, u32)>,
    /// Write the film (the exact sums of the passes, with what `penumbra merge` checks) to
    /// this .pfilm file; then the image is written only if -o is given.
    #[arg(long)]
    film: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("outputs").required(true).multiple(true).args(["output", "film"])))]
struct MergeArgs {
    /// Film files written by `penumbra render --film`, parts of one render.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// The merged image (.png, .exr, .pfm).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Also (or only) write the merged film here.
    #[arg(long)]
    film: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct SlurmArgs {
    /// The scene file (TOML); every node must read it at the same path.
    scene: PathBuf,
    /// Array tasks: each renders an even share of the passes.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=crate::slurm::MAX_TASKS as i64))]
    tasks: u32,
    /// Samples per pixel (overrides [render] samples).
    #[arg(long, value_parser = clap::value_parser!(u32).range(Count::SAMPLES.flag_range()))]
    samples: Option<u32>,
    /// The merged image (.png, .exr, .pfm), written by the merge job.
    #[arg(short, long)]
    output: PathBuf,
    /// The Slurm partition (sbatch --partition); default: the cluster's.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit of each task (sbatch --time, e.g. 30:00 or 1-00:00:00).
    #[arg(long)]
    time: Option<String>,
    /// Cores for each task (sbatch --cpus-per-task); the task renders on as many threads.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(Count::THREADS.flag_range()))]
    cpus_per_task: u16,
    /// The folder for the job scripts, the parts and the logs. Default: beside the image,
    /// named after it with .slurm.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Print the two job scripts and submit nothing.
    #[arg(long)]
    dry_run: bool,
}

#[derive(clap::Args, Debug)]
struct ChartArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// The chart (PNG). Default: the scene's name with -chart.png, in the current directory.
    /// The reference image is cached beside it.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Also write every run here, as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// The samplers to chart, comma-separated (default: all four).
    #[arg(long, value_delimiter = ',', value_parser = sampler_name)]
    samplers: Vec<SamplerKind>,
    /// The largest sample count; counts run 1, 2, 4, ... up to it.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=65536))]
    max_samples: u32,
    /// Renders (seeds 1 to K) at each count.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=64))]
    seeds: u64,
    /// A reference image (linear EXR at the chart's size) instead of rendering one at 16
    /// times --max-samples.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// What the curves compare, everything else fixed: every sampler, 1, 4 and 20
    /// reflection or shadow rays at the first hit, the two ways of sampling a light, or
    /// glossy highlights with and without light sampling.
    #[arg(long, value_enum, default_value_t = Compare::Samplers)]
    compare: Compare,
    /// Worker threads (default: one per core), at most 256.
    #[arg(long, value_parser = clap::value_parser!(u16).range(Count::THREADS.flag_range()))]
    threads: Option<u16>,
    /// Image width in pixels (overrides [render] width).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    width: Option<u32>,
    /// Image height in pixels (overrides [render] height).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,
}

/// The choices `penumbra chart --compare` charts, one curve per setting.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Compare {
    /// One curve per sampler (--samplers).
    Samplers,
    /// reflection_rays = 1, 4, 20 at the first hit, with the first of --samplers (or the
    /// scene's sampler).
    ReflectionRays,
    /// shadow_rays = 1, 4, 20 per light at the first hit, likewise.
    ShadowRays,
    /// light_sampling = cone (uniform in the cone the light subtends) against surface (the
    /// paper's points by polar and azimuth angle), likewise.
    LightSampling,
    /// glossy_lights = reflection (rays alone) against mis (with light sampling), likewise.
    GlossyLights,
    /// Every pixel every pass against adaptive sampling (`adaptive = true`), likewise.
    Adaptive,
    /// Passes in two independent halves, which estimate the error (`error_estimate =
    /// true`), against one pattern of the whole target (`false`), likewise.
    ErrorEstimate,
}

/// The budgets `--compare reflection-rays` and `shadow-rays` chart: Cook's one ray a
/// sample, and the paper's 20 a hit.
const RAY_BUDGETS: [u32; 3] = [1, 4, 20];

/// The curves of `compare`.
fn curves(compare: Compare, samplers: &[SamplerKind], scene: &scene::Scene) -> Vec<chart::Curve> {
    if compare == Compare::Samplers {
        let mut samplers = samplers.to_vec();
        if samplers.is_empty() {
            samplers = SamplerKind::ALL.iter().map(|(k, _)| *k).collect();
        }
        samplers.dedup();
        return samplers.into_iter().map(chart::Curve::sampler).collect();
    }
    let sampler = samplers.first().copied().unwrap_or(scene.settings.sampler);
    let edits: Vec<chart::Edit> = match compare {
        Compare::ReflectionRays => RAY_BUDGETS.map(chart::Edit::ReflectionRays).into(),
        Compare::ShadowRays => RAY_BUDGETS.map(chart::Edit::ShadowRays).into(),
        Compare::GlossyLights => GlossyLights::ALL
            .iter()
            .map(|(m, _)| chart::Edit::GlossyLights(*m))
            .collect(),
        Compare::Adaptive => vec![chart::Edit::Adaptive(false), chart::Edit::Adaptive(true)],
        Compare::ErrorEstimate => vec![
            chart::Edit::ErrorEstimate(true),
            chart::Edit::ErrorEstimate(false),
        ],
        Compare::LightSampling | Compare::Samplers => LightSampling::ALL
            .iter()
            .map(|(m, _)| chart::Edit::LightSampling(*m))
            .collect(),
    };
    edits
        .into_iter()
        .map(|e| chart::Curve::edited(sampler, e))
        .collect()
}

/// Parses `A..B`.
fn pass_range(s: &str) -> Result<Range<u32>, String> {
    let (a, b) = s
        .split_once("..")
        .and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?)))
        .ok_or_else(|| format!("`{s}` is not a pass range A..B (passes A to B-1)"))?;
    if a >= b {
        return Err(format!("`{s}` is empty: A must be below B"));
    }
    Ok(a..b)
}

/// Parses `K/N`.
fn part_of(s: &str) -> Result<(u32, u32), String> {
    let (k, n) = s
        .split_once('/')
        .and_then(|(k, n)| Some((k.parse::<u32>().ok()?, n.parse::<u32>().ok()?)))
        .ok_or_else(|| format!("`{s}` is not a part K/N (share K, from 0, of N)"))?;
    if k >= n {
        return Err(format!("`{s}`: K counts from 0, so it must be below N"));
    }
    Ok((k, n))
}

fn sampler_name(s: &str) -> Result<SamplerKind, String> {
    SamplerKind::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = SamplerKind::ALL.iter().map(|(_, n)| *n).collect();
        format!("unknown sampler `{s}`; known: {}", names.join(", "))
    })
}

/// Why a command failed, and the exit status that says so.
enum Failure {
    Input(String),
    Output(String),
}

/// Parses the process arguments and runs the command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = crate::files::remove_temporaries_on_signal() {
        eprintln!("warning: {e}");
    }
    let result = match cli.command {
        Some(Command::Render(args)) => render(args),
        Some(Command::Chart(args)) => chart(args),
        Some(Command::Merge(args)) => merge(args),
        Some(Command::Slurm(args)) => slurm(args),
        #[cfg(feature = "gui")]
        Some(Command::View(args)) => return view(args),
        #[cfg(feature = "gui")]
        None => return view(ViewArgs::default()),
        #[cfg(not(feature = "gui"))]
        None => {
            use clap::CommandFactory;
            let _ = Cli::command().print_help();
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Output(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}

#[cfg(feature = "gui")]
fn view(args: ViewArgs) -> ExitCode {
    let scene = args.scene.unwrap_or_else(|| PathBuf::from(DEMO_SCENE));
    let snapshot = args
        .snapshot_after
        .zip(args.snapshot)
        .map(|(after, path)| crate::app::SnapshotPlan { after, path });
    crate::app::run(Some(scene), snapshot, args.threads.map_or(0, usize::from))
}

fn render(args: RenderArgs) -> Result<(), Failure> {
    let loading = std::time::Instant::now();
    let file_scene = scene::load(&args.scene).map_err(|e| Failure::Input(e.to_string()))?;
    let load_seconds = loading.elapsed().as_secs_f64();
    let snapshot = args
        .settings_from
        .as_deref()
        .map(|png| {
            read_snapshot(png)
                .and_then(|mut s| {
                    s.settings = s.settings.checked(&file_scene)?;
                    Ok(s)
                })
                .map_err(|e| Failure::Input(format!("--settings-from {}: {e}", png.display())))
        })
        .transpose()?;
    if let (Some(s), Some(png)) = (&snapshot, &args.settings_from) {
        warn_of_other_scene(png, s, &file_scene);
    }
    let settings = snapshot
        .as_ref()
        .map_or_else(|| Settings::from_scene(&file_scene), |s| s.settings.clone());
    let mut scene = settings.apply(&file_scene);
    if let Some((w, h)) = snapshot.as_ref().and_then(|s| s.size) {
        (scene.settings.width, scene.settings.height) = (w, h);
    }
    apply_overrides(&mut scene.settings, &args)?;
    // A snapshot taken before its target holds fewer passes of the target's pattern.
    let passes = match (args.samples, snapshot.as_ref().and_then(|s| s.passes)) {
        (None, Some(p)) => p.clamp(1, scene.settings.samples),
        _ => scene.settings.samples,
    };
    let range = passes_of(&args, passes, scene.settings.samples)?;
    // A film file is an output of its own: the image then only where asked for.
    let output = match (&args.output, &args.film) {
        (Some(p), _) => Some(p.clone()),
        (None, Some(_)) => None,
        (None, None) => Some(PathBuf::from(format!("{}.png", scene.name))),
    };
    let format = output
        .as_deref()
        .map(ImageFormat::from_path)
        .transpose()
        .map_err(Failure::Input)?;
    if let Some(film) = &args.film {
        film_path(film, "--film")?;
    }
    for w in &scene.warnings {
        eprintln!("warning: {}: {w}", args.scene.display());
    }
    check_outputs(&args, output.as_deref(), &scene)?;
    let pool = thread_pool(args.threads)?;
    let threads = pool.current_num_threads();
    let building = std::time::Instant::now();
    let format = format.unwrap_or(ImageFormat::Pfm);
    let limit = Limit::current(args.max_memory);
    let (bvh, estimate) = build_within(&scene, format, &pool, limit.as_ref())?;
    let setup = Setup {
        load_seconds,
        build_seconds: building.elapsed().as_secs_f64(),
        hierarchy_bytes: bvh.heap_bytes(),
        scene_bytes: crate::memory::scene_bytes(&scene),
    };
    let mut session = RenderSession::from_pass(scene, bvh, range.start).map_err(Failure::Input)?;
    pool.install(|| run_passes(&mut session, range.clone()));
    let stats = session.stats();
    let history = session.history().records();
    if stats.rays.invalid > 0 {
        eprintln!(
            "warning: {} sample(s) came out NaN or infinite and were left out of the image",
            stats.rays.invalid
        );
    }
    // The pass buffer and the hierarchy go before the image is resolved and encoded.
    let (scene, film) = session.finish();
    let pixels = film.resolve();
    let image = Image {
        width: film.width(),
        height: film.height(),
        pixels: &pixels,
        exposure: settings.exposure(),
    };
    let settings = Settings {
        samples: scene.settings.samples,
        sampler: scene.settings.sampler.name().to_string(),
        seed: scene.settings.seed,
        adaptive: scene.settings.adaptive,
        error_estimate: scene.settings.error_estimate,
        ..settings
    };
    let provenance = Provenance::of(&scene, &args.scene, &settings);
    if let Some(output) = &output {
        let meta = provenance.metadata(stats.passes, stats.time.as_secs_f64());
        write_image(output, image, &meta).map_err(Failure::Output)?;
    }
    if let Some(path) = &args.film {
        let header = Header {
            rays: stats.rays.total(),
            invalid_samples: stats.rays.invalid,
            seconds: stats.time.as_secs_f64(),
            ..Header::new(provenance, range)
        };
        film_file::write(path, &header, &film).map_err(Failure::Output)?;
    }
    if let Some(path) = &args.stats_json {
        let report = Report {
            scene: &scene,
            film: &film,
            stats: &stats,
            threads,
            estimate: &estimate,
            setup: &setup,
            history: &history,
        };
        write_stats(path, &report).map_err(Failure::Output)?;
    }
    Ok(())
}

fn chart(args: ChartArgs) -> Result<(), Failure> {
    let mut scene = scene::load(&args.scene).map_err(|e| Failure::Input(e.to_string()))?;
    let s = &mut scene.settings;
    (s.width, s.height) = (
        args.width.unwrap_or(s.width),
        args.height.unwrap_or(s.height),
    );
    RenderSettings::check_size(s.width, s.height)
        .map_err(|e| Failure::Input(format!("--width/--height: {e}")))?;
    let curves = curves(args.compare, &args.samplers, &scene);
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}-chart.png", scene.name)));
    if ImageFormat::from_path(&output) != Ok(ImageFormat::Png) {
        return Err(Failure::Input(format!(
            "{}: a chart is written as PNG; name it .png",
            output.display()
        )));
    }
    let from = ReferenceFrom::choose(&args, &scene, &output);
    let mut outputs = vec![("-o", output.as_path())];
    outputs.extend(args.csv.as_deref().map(|c| ("--csv", c)));
    if let ReferenceFrom::Render(cache, _) = &from {
        outputs.push(("the reference cache", cache.as_path()));
    }
    let mut inputs: Vec<PathBuf> = scene.sources.iter().map(|s| s.path.clone()).collect();
    inputs.extend(args.reference.iter().cloned());
    crate::files::check_outputs(&outputs, &inputs).map_err(Failure::Output)?;
    let pool = thread_pool(args.threads)?;
    let limit = Limit::current(None);
    let (bvh, _) = build_within(&scene, ImageFormat::Exr, &pool, limit.as_ref())?;
    let runs_passes = chart::total_passes(curves.len(), args.max_samples, args.seeds);
    let bar = progress_bar(runs_passes + from.passes());
    let tick = || bar.inc(1);
    let reference = pool.install(|| from.image(&scene, &bvh, &output, &bar, &tick))?;
    bar.set_message("runs");
    let plan = (curves.as_slice(), args.max_samples, args.seeds);
    let runs = pool
        .install(|| chart::measure(&scene, &bvh, &reference, plan, &tick))
        .map_err(Failure::Input)?;
    bar.finish_and_clear();
    if let Some(csv) = &args.csv {
        write_output(csv, |w| w.write_all(chart::csv(&runs).as_bytes()))
            .map_err(|e| Failure::Output(format!("{}: cannot write: {e}", csv.display())))?;
    }
    let lines: Vec<(String, Vec<chart::Point>)> = curves
        .iter()
        .map(|c| (c.setting.clone(), chart::points(&runs, &c.setting)))
        .collect();
    let title = format!(
        "{}: {} x {}, {} thread(s), {} seed(s), reference {}",
        scene.name,
        scene.settings.width,
        scene.settings.height,
        pool.current_num_threads(),
        args.seeds,
        from.name()
    );
    const CHART: (u32, u32) = (1280, 560);
    let rgb = crate::plot::draw(&lines, &title, CHART).map_err(Failure::Output)?;
    crate::output::write_rgb8_png(&output, CHART, &rgb, &[]).map_err(Failure::Output)?;
    print_summary(&lines);
    Ok(())
}

fn merge(args: MergeArgs) -> Result<(), Failure> {
    if let Some(film) = &args.film {
        film_path(film, "--film")?;
    }
    if let Some(o) = &args.output {
        ImageFormat::from_path(o).map_err(Failure::Input)?;
    }
    let mut outputs: Vec<(&str, &Path)> = args
        .output
        .as_deref()
        .map(|o| ("-o", o))
        .into_iter()
        .collect();
    outputs.extend(args.film.as_deref().map(|f| ("--film", f)));
    crate::files::check_outputs(&outputs, &args.parts).map_err(Failure::Output)?;
    let film_file::Merged { header, film } =
        film_file::merge(&args.parts).map_err(Failure::Input)?;
    let p = &header.provenance;
    if let Some(output) = &args.output {
        let pixels = film.resolve();
        let image = Image {
            width: film.width(),
            height: film.height(),
            pixels: &pixels,
            exposure: p.settings.exposure(),
        };
        let meta = p.metadata(film.passes(), header.seconds);
        write_image(output, image, &meta).map_err(Failure::Output)?;
    }
    if let Some(path) = &args.film {
        film_file::write(path, &header, &film).map_err(Failure::Output)?;
    }
    let estimate = film
        .estimated_rmse()
        .map_or(String::new(), |e| format!("; estimated RMSE {e:.3e}"));
    println!(
        "merged {} part(s) of {}: {}; {} rays in {:.2} s of rendering{estimate}",
        args.parts.len(),
        p.scene,
        header.holds(),
        header.rays,
        header.seconds
    );
    if header.pass_count() < p.settings.samples {
        eprintln!("warning: the merge holds {}", header.holds());
    }
    Ok(())
}

fn slurm(args: SlurmArgs) -> Result<(), Failure> {
    let mut scene = scene::load(&args.scene).map_err(|e| Failure::Input(e.to_string()))?;
    scene.settings.samples = args.samples.unwrap_or(scene.settings.samples);
    ImageFormat::from_path(&args.output).map_err(Failure::Input)?;
    let absolute = |p: &Path| {
        std::path::absolute(p).map_err(|e| Failure::Input(format!("{}: {e}", p.display())))
    };
    let output = absolute(&args.output)?;
    let dir = match &args.dir {
        Some(d) => absolute(d)?,
        None => output.with_extension("slurm"),
    };
    let binary = std::env::current_exe()
        .map_err(|e| Failure::Input(format!("cannot find the penumbra binary: {e}")))?;
    let job = crate::slurm::Job {
        name: scene.name.clone(),
        binary,
        scene: absolute(&args.scene)?,
        tasks: args.tasks,
        samples: scene.settings.samples,
        output,
        dir,
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus_per_task: args.cpus_per_task,
    };
    job.check().map_err(Failure::Input)?;
    let inputs: Vec<PathBuf> = scene.sources.iter().map(|s| s.path.clone()).collect();
    crate::files::check_outputs(&[("-o", &job.output)], &inputs).map_err(Failure::Output)?;
    if args.dry_run {
        println!(
            "# {}/render.sbatch\n{}",
            job.dir.display(),
            job.render_script()
        );
        println!(
            "# {}/merge.sbatch\n{}",
            job.dir.display(),
            job.merge_script()
        );
        return Ok(());
    }
    let ids = job.submit().map_err(Failure::Output)?;
    println!(
        "submitted the render array {} ({} tasks) and the merge job {} (after every task succeeds)",
        ids.array, job.tasks, ids.merge
    );
    println!("the image will be at {}", job.output.display());
    println!(
        "parts in {}, logs in {}; follow with: squeue -j {},{}",
        job.dir.join("parts").display(),
        job.dir.join("logs").display(),
        ids.array,
        ids.merge
    );
    Ok(())
}

/// Where a chart's reference image comes from.
enum ReferenceFrom {
    /// `--reference`.
    Given(PathBuf),
    /// The cache beside the chart, still current, of this many samples.
    Cached(PathBuf, u32),
    /// Rendered at this many samples, then cached at the path.
    Render(PathBuf, u32),
}

impl ReferenceFrom {
    fn choose(args: &ChartArgs, scene: &scene::Scene, output: &Path) -> Self {
        let samples = chart::reference_samples(args.max_samples);
        let cache = chart::reference_cache(output, &chart::reference_key(scene, samples));
        match &args.reference {
            Some(path) => Self::Given(path.clone()),
            None if cache.is_file() => Self::Cached(cache, samples),
            None => Self::Render(cache, samples),
        }
    }

    /// Passes it renders, for the progress bar.
    fn passes(&self) -> u64 {
        match self {
            Self::Render(_, samples) => *samples as u64,
            _ => 0,
        }
    }

    /// How the chart's title names it.
    fn name(&self) -> String {
        match self {
            Self::Given(p) => p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned(),
            Self::Cached(_, samples) => format!("{samples} spp, cached"),
            Self::Render(_, samples) => format!("{samples} spp"),
        }
    }

    /// The reference image, read or rendered (and cached, its stale predecessors removed).
    fn image(
        &self,
        scene: &scene::Scene,
        bvh: &std::sync::Arc<crate::bvh::Bvh>,
        output: &Path,
        bar: &ProgressBar,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Vec<crate::color::Rgb>, Failure> {
        let size = (scene.settings.width, scene.settings.height);
        let read = |path: &Path, what: String| {
            chart::read_reference(path, size).map_err(|e| Failure::Input(format!("{what}: {e}")))
        };
        match self {
            Self::Given(path) => read(path, format!("--reference {}", path.display())),
            Self::Cached(cache, _) => {
                bar.suspend(|| eprintln!("reference: reusing {}", cache.display()));
                read(cache, cache.display().to_string())
            }
            Self::Render(cache, samples) => {
                bar.suspend(|| {
                    eprintln!(
                        "reference: rendering {samples} samples into {}",
                        cache.display()
                    )
                });
                bar.set_message("reference");
                let pixels =
                    chart::render_reference(scene, bvh, *samples, tick).map_err(Failure::Input)?;
                let image = Image {
                    width: size.0,
                    height: size.1,
                    pixels: &pixels,
                    exposure: 1.0,
                };
                write_image(cache, image, &[]).map_err(Failure::Output)?;
                for stale in chart::stale_references(output, cache) {
                    let _ = std::fs::remove_file(stale);
                }
                Ok(pixels)
            }
        }
    }
}

/// One line per curve on stdout: the fitted slopes and where the largest count ended.
fn print_summary(lines: &[(String, Vec<chart::Point>)]) {
    for (name, points) in lines {
        let slope = |x: &dyn Fn(&chart::Point) -> f64| {
            let pairs: Vec<(f64, f64)> = points.iter().map(|p| (x(p), p.rmse)).collect();
            chart::log_log_slope(&pairs).map_or("-".into(), |s| format!("{s:.3}"))
        };
        let Some(last) = points.last() else { continue };
        let estimate = last.estimated_rmse.map_or(String::new(), |e| {
            format!(", estimate / truth {:.2}", e / last.rmse)
        });
        println!(
            "{name}: slope {} against samples, {} against seconds; {} spp: RMSE {:.3e} in {:.3} s{estimate}",
            slope(&|p| p.samples as f64),
            slope(&|p| p.seconds),
            last.samples,
            last.rmse,
            last.seconds
        );
    }
}

fn thread_pool(threads: Option<u16>) -> Result<rayon::ThreadPool, Failure> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.map_or(0, usize::from))
        .build()
        .map_err(|e| Failure::Input(format!("--threads: {e}")))
}

/// A progress bar on stderr when it is a terminal, hidden otherwise.
fn progress_bar(len: u64) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template("{bar:30} pass {pos}/{len} {msg} ETA {eta}")
            .expect("the template is valid"),
    );
    bar
}

/// Says on stderr how the scene differs from the one a `--settings-from` image was made from:
/// its settings then describe another scene, and the image will not be reproduced.
fn warn_of_other_scene(png: &Path, snapshot: &Snapshot, scene: &scene::Scene) {
    let now = scene::source::listing(&scene.sources);
    let recorded = snapshot.sources.as_deref().unwrap_or("");
    let differences = scene::source::differences(recorded, &now);
    if !differences.is_empty() {
        eprintln!(
            "warning: --settings-from {}: {}; the image will not be reproduced",
            png.display(),
            differences.join("; ")
        );
    }
}

/// Refuses, before any work, outputs that would destroy an input or each other, or whose
/// folder takes no new file.
fn check_outputs(
    args: &RenderArgs,
    output: Option<&Path>,
    scene: &scene::Scene,
) -> Result<(), Failure> {
    let mut outputs: Vec<(&str, &Path)> = output.map(|o| ("-o", o)).into_iter().collect();
    outputs.extend(args.stats_json.as_deref().map(|p| ("--stats-json", p)));
    outputs.extend(args.film.as_deref().map(|p| ("--film", p)));
    let mut inputs: Vec<PathBuf> = scene.sources.iter().map(|s| s.path.clone()).collect();
    inputs.extend(args.settings_from.iter().cloned());
    crate::files::check_outputs(&outputs, &inputs).map_err(Failure::Output)
}

/// The hierarchy of `scene`, built on `pool`, and the render's memory estimate, checked
/// against `limit` twice: before the build, with the bound of its plan and the least
/// hierarchy there can be, and after the plan, with its exact sizes, so that a scene too
/// large is refused before the hierarchy's arrays, the film and the buffers are allocated.
fn build_within(
    scene: &scene::Scene,
    format: ImageFormat,
    pool: &rayon::ThreadPool,
    limit: Option<&Limit>,
) -> Result<(std::sync::Arc<crate::bvh::Bvh>, Estimate), Failure> {
    let threads = pool.current_num_threads();
    let check = |e: &Estimate| match limit {
        Some(l) => e.check(l, threads).map_err(Failure::Input),
        None => Ok(()),
    };
    check(&Estimate::render(scene, format, None))?;
    let plan = pool.install(|| crate::bvh::Bvh::plan(&scene.primitives, scene.camera.shutter));
    let estimate = Estimate::render(scene, format, Some(&plan));
    check(&estimate)?;
    let bvh = pool.install(|| plan.finish(&scene.primitives));
    Ok((std::sync::Arc::new(bvh), estimate))
}

fn apply_overrides(s: &mut RenderSettings, args: &RenderArgs) -> Result<(), Failure> {
    s.samples = args.samples.unwrap_or(s.samples);
    s.sampler = args.sampler.unwrap_or(s.sampler);
    s.seed = args.seed.unwrap_or(s.seed);
    s.adaptive |= args.adaptive;
    s.error_estimate &= !args.no_estimate;
    if s.adaptive && !s.error_estimate {
        let flag = if args.adaptive {
            "--adaptive: the scene sets render.error_estimate = false"
        } else {
            "--no-estimate: the scene samples adaptively (render.adaptive = true)"
        };
        return Err(Failure::Input(format!(
            "{flag}, and adaptive sampling plans by the error estimate"
        )));
    }
    s.width = args.width.unwrap_or(s.width);
    s.height = args.height.unwrap_or(s.height);
    RenderSettings::check_size(s.width, s.height)
        .map_err(|e| Failure::Input(format!("--width/--height: {e}")))
}

/// The passes `render` renders: `--passes`, `--part`, or the first `passes`.
fn passes_of(args: &RenderArgs, passes: u32, target: u32) -> Result<Range<u32>, Failure> {
    let range = match (&args.passes, args.part) {
        (Some(r), _) if r.end > target => {
            return Err(Failure::Input(format!(
            "--passes {}..{}: the target is {target} samples, so a range must lie in 0..{target}",
            r.start, r.end
        )))
        }
        (Some(r), _) => r.clone(),
        (None, Some((k, n))) => film_file::share(k, n, target),
        (None, None) => 0..passes,
    };
    if range.is_empty() {
        return Err(Failure::Input(format!(
            "--part {}/{}: {} shares of {target} passes leave this one empty; use at most {target}",
            args.part.map_or(0, |p| p.0),
            args.part.map_or(0, |p| p.1),
            args.part.map_or(0, |p| p.1),
        )));
    }
    Ok(range)
}

/// Refuses a film file not named `.pfilm`, so an image name is not taken for one.
fn film_path(path: &Path, flag: &str) -> Result<(), Failure> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("pfilm") => Ok(()),
        _ => Err(Failure::Input(format!(
            "{flag} {}: name film files .pfilm",
            path.display()
        ))),
    }
}

/// Runs the passes of `range` with a progress bar on a terminal's stderr.
fn run_passes(session: &mut RenderSession, range: Range<u32>) {
    let bar = progress_bar(range.len() as u64);
    while session.film().next_pass() < range.end {
        session.run_pass(&|| false);
        let stats = session.stats();
        bar.set_position(stats.passes as u64);
        let error = session
            .estimated_rmse()
            .map_or(String::new(), |e| format!(", estimated RMSE {e:.2e}"));
        bar.set_message(format!(
            "{:.2} Mrays/s{error}",
            stats.rays_per_second() / 1e6
        ));
    }
    bar.finish_and_clear();
}

/// What `--stats-json` reports.
struct Report<'a> {
    scene: &'a scene::Scene,
    film: &'a crate::film::Film,
    stats: &'a SessionStats,
    threads: usize,
    estimate: &'a Estimate,
    setup: &'a Setup,
    history: &'a [crate::render::PassStats],
}

/// What a render costs before its first pass: reading the scene and building the
/// hierarchy, in time and in bytes.
struct Setup {
    load_seconds: f64,
    build_seconds: f64,
    hierarchy_bytes: u64,
    /// The scene's primitives, triangle attributes and textures.
    scene_bytes: u64,
}

fn write_stats(path: &Path, r: &Report) -> Result<(), String> {
    let stats = r.stats;
    let json = serde_json::json!({
        "scene": r.scene.name,
        "width": r.film.width(),
        "height": r.film.height(),
        "passes": stats.passes,
        "rays": stats.rays.total(),
        "camera_rays": stats.rays.camera,
        "shadow_rays": stats.rays.shadow,
        "reflection_rays": stats.rays.reflection,
        "transmission_rays": stats.rays.transmission,
        "invalid_samples": stats.rays.invalid,
        "seconds": stats.time.as_secs_f64(),
        "rays_per_second": stats.rays_per_second(),
        "passes_per_second": stats.passes_per_second(),
        "threads": r.threads,
        "estimated_rmse": r.film.estimated_rmse(),
        "memory_estimate_bytes": r.estimate.peak,
        "peak_resident_bytes": crate::memory::peak_resident(),
        "load_seconds": r.setup.load_seconds,
        "hierarchy_build_seconds": r.setup.build_seconds,
        "primitives": r.scene.primitives.len(),
        "hierarchy_bytes": r.setup.hierarchy_bytes,
        "scene_bytes": r.setup.scene_bytes,
        "bytes_per_primitive": (r.setup.hierarchy_bytes + r.setup.scene_bytes) as f64
            / r.scene.primitives.len().max(1) as f64,
        "film_bytes_per_pixel": crate::memory::film_bytes_per_pixel(r.scene.settings.error_estimate),
        "history": r.history.iter().map(|p| serde_json::json!({
            "pass": p.pass,
            "seconds": p.time.as_secs_f64(),
            "elapsed_seconds": p.elapsed.as_secs_f64(),
            "camera_rays": p.rays.camera,
            "shadow_rays": p.rays.shadow,
            "reflection_rays": p.rays.reflection,
            "transmission_rays": p.rays.transmission,
            "invalid_samples": p.rays.invalid,
            "estimated_rmse": p.estimated_rmse,
        })).collect::<Vec<_>>(),
    });
    write_output(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })
    .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}
