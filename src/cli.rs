//! The command line: `penumbra render SCENE` renders headless to PNG, EXR or PFM with a
//! progress bar and optional JSON statistics.
//!
//! Exit status: 0 on success, 2 for bad input (scene file, flags, image size), 1 when the
//! output cannot be written.

use crate::output::{write_atomically, write_image, Image, ImageFormat};
use crate::render::{RenderSession, SessionStats};
use crate::sampling::SamplerKind;
use crate::scene::{self, RenderSettings, Scene, MAX_SAMPLES};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

/// penumbra: a progressive distribution ray tracer.
#[derive(Parser, Debug)]
#[command(name = "penumbra", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene file headless to an image.
    Render(RenderArgs),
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
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES as i64))]
    samples: Option<u32>,
    /// Sample pattern (overrides [render] sampler).
    #[arg(long, value_parser = sampler_name)]
    sampler: Option<SamplerKind>,
    /// Random seed (overrides [render] seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    /// Image width in pixels (overrides [render] width).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    width: Option<u32>,
    /// Image height in pixels (overrides [render] height).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,
    /// Write {"width","height","passes","rays","seconds","rays_per_second",...} here.
    #[arg(long)]
    stats_json: Option<PathBuf>,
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
    let result = match cli.command {
        Command::Render(args) => render(args),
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

fn render(args: RenderArgs) -> Result<(), Failure> {
    let mut scene = scene::load(&args.scene).map_err(|e| Failure::Input(e.to_string()))?;
    apply_overrides(&mut scene.settings, &args)?;
    let output = match &args.output {
        Some(p) => p.clone(),
        None => PathBuf::from(format!("{}.png", scene.name)),
    };
    ImageFormat::from_path(&output).map_err(Failure::Input)?;
    for w in &scene.warnings {
        eprintln!("warning: {}: {w}", args.scene.display());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.map_or(0, usize::from))
        .build()
        .map_err(|e| Failure::Input(format!("--threads: {e}")))?;
    let mut session = RenderSession::new(scene).map_err(Failure::Input)?;
    pool.install(|| run_to_target(&mut session));
    let threads = pool.current_num_threads();
    let stats = session.stats();
    let film = session.film();
    let pixels = film.resolve();
    let image = Image {
        width: film.width(),
        height: film.height(),
        pixels: &pixels,
    };
    write_image(
        &output,
        image,
        &metadata(session.scene(), &args.scene, &stats),
    )
    .map_err(Failure::Output)?;
    if let Some(path) = &args.stats_json {
        write_stats(path, &session, &stats, threads).map_err(Failure::Output)?;
    }
    Ok(())
}

fn apply_overrides(s: &mut RenderSettings, args: &RenderArgs) -> Result<(), Failure> {
    s.samples = args.samples.unwrap_or(s.samples);
    s.sampler = args.sampler.unwrap_or(s.sampler);
    s.seed = args.seed.unwrap_or(s.seed);
    s.width = args.width.unwrap_or(s.width);
    s.height = args.height.unwrap_or(s.height);
    RenderSettings::check_size(s.width, s.height)
        .map_err(|e| Failure::Input(format!("--width/--height: {e}")))
}

/// Runs passes to the target with a progress bar on a terminal's stderr.
fn run_to_target(session: &mut RenderSession) {
    let target = session.scene().settings.samples;
    let bar = ProgressBar::with_draw_target(
        Some(target as u64),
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
    let never = AtomicBool::new(false);
    while !session.is_done() {
        session.run_pass(&never);
        let stats = session.stats();
        bar.set_position(stats.passes as u64);
        bar.set_message(format!("{:.2} Mrays/s", stats.rays_per_second() / 1e6));
    }
    bar.finish_and_clear();
}

/// What it takes to reproduce the image, for the PNG's text chunks.
fn metadata(scene: &Scene, path: &Path, stats: &SessionStats) -> Vec<(String, String)> {
    let s = &scene.settings;
    [
        (
            "Software",
            format!("penumbra {}", env!("CARGO_PKG_VERSION")),
        ),
        ("penumbra.scene", scene.name.clone()),
        ("penumbra.scene_file", path.display().to_string()),
        ("penumbra.sampler", s.sampler.name().to_string()),
        ("penumbra.samples", stats.passes.to_string()),
        ("penumbra.seed", s.seed.to_string()),
        ("penumbra.size", format!("{}x{}", s.width, s.height)),
        (
            "penumbra.render_seconds",
            format!("{:.3}", stats.time.as_secs_f64()),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn write_stats(
    path: &Path,
    session: &RenderSession,
    stats: &SessionStats,
    threads: usize,
) -> Result<(), String> {
    let film = session.film();
    let json = serde_json::json!({
        "scene": session.scene().name,
        "width": film.width(),
        "height": film.height(),
        "passes": stats.passes,
        "rays": stats.rays.total(),
        "camera_rays": stats.rays.camera,
        "shadow_rays": stats.rays.shadow,
        "reflection_rays": stats.rays.reflection,
        "invalid_samples": stats.rays.invalid,
        "seconds": stats.time.as_secs_f64(),
        "rays_per_second": stats.rays_per_second(),
        "passes_per_second": stats.passes_per_second(),
        "threads": threads,
        "estimated_rmse": film.estimated_rmse(),
    });
    write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })
    .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}
