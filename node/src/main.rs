//! `haptic-node`: the haptic armor's command-line front end.

use anyhow::{Context, Result};
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use haptic_core::config::{NodeConfig, NodeSetup};
use haptic_core::sensors::SensorLayout;
use haptic_core::sim::scenario::Scenario;
use haptic_core::trace::TraceWriter;
use haptic_node::runtime::NodeOptions;
use haptic_runtime::zenoh::ZenohArgs;
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Haptic armor: touch sensing and command recognition for a robot arm.
#[derive(Debug, Parser)]
#[command(
    version,
    after_help = "Examples:\n  haptic-node run --robot-id robot-1                     the simulated armor and arm, Zenoh on loopback\n  haptic-node run --config config/six-axis.toml --source zenoh --connect tcp/router:7447\n  haptic-node simulate scenarios/tour.toml -o tour.csv   a scripted tour into a trace and its truth\n  haptic-node replay tour.csv                            the trace through the recognizer, JSON lines out\n  haptic-node config --set recognition.emergency_force_n=30"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// Options every subcommand shares.
#[derive(Debug, clap::Args)]
struct ConfigArgs {
    /// Node configuration (TOML); the paper's armor when omitted.
    #[arg(long, short = 'c', value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override one configuration key, e.g. `--set recognition.emergency_force_n=30`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run the live node: the 1 kHz sensing loop with its safety reflex, the
    /// (simulated by default) arm, and everything on Zenoh.
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        /// The robot's id (overrides `node.robot_id`).
        #[arg(long, value_name = "ID")]
        robot_id: Option<String>,
        /// Sensor source: sim, replay, zenoh or netft (overrides `node.source`).
        #[arg(long, value_name = "SOURCE")]
        source: Option<String>,
        /// The trace for `--source replay` (overrides `node.replay_file`).
        #[arg(long, value_name = "FILE")]
        replay_file: Option<String>,
        /// Record every sample sensed, in the replay CSV format.
        #[arg(long, value_name = "FILE")]
        record: Option<PathBuf>,
        /// Record the node as MCAP (ROS 2 profile): the raw readings and
        /// every ROS 2 topic, for Foxglove, `ros2 bag play` and `replay`.
        #[arg(long, value_name = "FILE")]
        record_mcap: Option<PathBuf>,
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
    /// Replay a recorded sensor trace (CSV, or the raw readings of an MCAP
    /// recording) and print contacts and commands as JSON lines on stdout.
    Replay {
        /// The trace: header `t,f1x,f1y,f1z,...`, one row per sample; `-` for
        /// stdin; a `.mcap` file: its haptic_msgs/msg/Readings messages.
        trace: PathBuf,
        /// Also record the replay as MCAP (ROS 2 profile: ros2msg schemas,
        /// CDR): the readings, wrench, contacts and commands, for Foxglove
        /// and `ros2 bag play`.
        #[arg(long, value_name = "OUT.mcap")]
        mcap: Option<PathBuf>,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Simulate a touch scenario (TOML) into a trace and its ground truth.
    Simulate {
        /// The scenario file.
        scenario: PathBuf,
        /// Where to write the trace [default: the scenario's name with .csv].
        #[arg(long, short = 'o', value_name = "FILE")]
        out: Option<PathBuf>,
        /// Where to write the ground truth [default: the trace's name with .truth.json].
        #[arg(long, value_name = "FILE")]
        truth: Option<PathBuf>,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Calibrate the sensors from a recorded session of known loads (a
    /// reference weight on marked points, the shell alone, at several arm
    /// orientations): each sensor's gain and cross-talk by least squares.
    /// The calibration is written only if the fit is good; the node loads
    /// it with `node.calibration_file`.
    #[command(after_help = "Examples:
  haptic-node calibrate config/calibration-plan.toml --schedule          when to place the weight
  haptic-node calibrate config/calibration-plan.toml --simulate s.csv    a simulated session
  haptic-node calibrate config/calibration-plan.toml s.csv -o cal.toml  fit, report, write
  haptic-node run --set node.calibration_file=cal.toml")]
    Calibrate {
        /// The session's plan (TOML): the weight, the steps and their timing.
        plan: PathBuf,
        /// The recorded session (the replay CSV format, e.g. from
        /// `haptic-node run --record`), starting untouched at home.
        session: Option<PathBuf>,
        /// Where to write the calibration.
        #[arg(
            long,
            short = 'o',
            value_name = "FILE",
            default_value = "calibration.toml"
        )]
        out: PathBuf,
        /// Print the plan's schedule (when each step is held) and exit.
        #[arg(long)]
        schedule: bool,
        /// Write a simulated session of the plan to FILE and exit (its
        /// sensors err as the plan's [simulate] section says; 3 % gain
        /// error and 1 % cross-talk, seed 1, without it).
        #[arg(long, value_name = "FILE")]
        simulate: Option<PathBuf>,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Check a configuration file and print it with every default filled in.
    Config {
        #[command(flatten)]
        config: ConfigArgs,
    },
}

fn main() -> ExitCode {
    haptic_runtime::init_logging("info");
    let cmd = Cli::command().mut_subcommand("run", |c| {
        haptic_runtime::zenoh::default_listen_help(c, "tcp/127.0.0.1:0")
    });
    let cli = match Cli::from_arg_matches(&cmd.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A TOML string literal.
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_owned()).to_string()
}

fn load(args: &ConfigArgs) -> Result<(NodeConfig, NodeSetup)> {
    let cfg = NodeConfig::load(args.config.as_deref(), &args.overrides)?;
    let (setup, _) = haptic_node::load_setup(&cfg)?;
    Ok((cfg, setup))
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Run {
            mut config,
            robot_id,
            source,
            replay_file,
            record,
            record_mcap,
            zenoh,
        } => {
            if let Some(id) = robot_id {
                config
                    .overrides
                    .push(format!("node.robot_id={}", toml_string(&id)));
            }
            if let Some(src) = source {
                config
                    .overrides
                    .push(format!("node.source={}", toml_string(&src)));
            }
            if let Some(f) = replay_file {
                config
                    .overrides
                    .push(format!("node.replay_file={}", toml_string(&f)));
            }
            let (cfg, _) = load(&config)?;
            let opts = NodeOptions {
                config: cfg,
                zenoh: zenoh.to_config("tcp/127.0.0.1:0")?,
                record,
                record_mcap,
            };
            // One worker: the async side only publishes and answers (the
            // loop has its own thread, Zenoh its own runtime), and a second
            // worker doubled its wake-ups to steal work there is not.
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .context("starting the async runtime")?;
            rt.block_on(haptic_node::runtime::run(
                opts,
                None,
                haptic_runtime::shutdown_signal(),
            ))?;
            Ok(())
        }
        Cmd::Replay {
            trace,
            mcap,
            config,
        } => {
            use haptic_node::replay::{McapSamples, replay_samples};
            let (_, setup) = load(&config)?;
            let out = BufWriter::with_capacity(1 << 16, std::io::stdout());
            let recording = match &mcap {
                Some(path) => {
                    let file = File::create(path)
                        .with_context(|| format!("cannot create {}", path.display()))?;
                    Some(
                        haptic_node::mcap::McapOut::new(
                            BufWriter::new(file),
                            &haptic_node::mcap::REPLAY_TOPICS,
                        )
                        .with_context(|| format!("writing {}", path.display()))?,
                    )
                }
                None => None,
            };
            let channels = setup.solver.channels();
            let six_axis = matches!(
                setup.solver.layout(),
                haptic_core::sensors::SensorLayout::SixAxis { .. }
            );
            let stats = if trace.extension().is_some_and(|e| e == "mcap") {
                let bytes = std::fs::read(&trace)
                    .with_context(|| format!("cannot open {}", trace.display()))?;
                let rows = haptic_node::mcap::read_readings(&bytes)
                    .with_context(|| format!("reading {}", trace.display()))?;
                let samples = McapSamples::new(rows, channels, six_axis)
                    .with_context(|| format!("reading {}", trace.display()))?;
                replay_samples(setup, samples, out, recording)
            } else if trace == Path::new("-") {
                let input = BufReader::with_capacity(1 << 16, std::io::stdin());
                let reader = haptic_core::trace::TraceReader::new(input, channels, six_axis)
                    .with_context(|| format!("replaying {}", trace.display()))?;
                replay_samples(setup, reader, out, recording)
            } else {
                let file = File::open(&trace)
                    .with_context(|| format!("cannot open {}", trace.display()))?;
                let input = BufReader::with_capacity(1 << 16, file);
                let reader = haptic_core::trace::TraceReader::new(input, channels, six_axis)
                    .with_context(|| format!("replaying {}", trace.display()))?;
                replay_samples(setup, reader, out, recording)
            }
            .with_context(|| format!("replaying {}", trace.display()))?;
            tracing::debug!(?stats, "replay done");
            if let Some(tare) = stats.tare.filter(|t| !t.is_ready()) {
                tracing::warn!(
                    "the trace never tared, nothing but emergency stops was recognised: {tare}"
                );
            }
            Ok(())
        }
        Cmd::Simulate {
            scenario,
            out,
            truth,
            config,
        } => {
            let (_, setup) = load(&config)?;
            let text = std::fs::read_to_string(&scenario)
                .with_context(|| format!("cannot read {}", scenario.display()))?;
            let spec = Scenario::from_toml(&text, &scenario.display().to_string())?;
            let six_axis = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
            let sim = spec
                .plan(&setup)
                .with_context(|| format!("in {}", scenario.display()))?;
            let out = out.unwrap_or_else(|| scenario.with_extension("csv"));
            let truth_path = truth.unwrap_or_else(|| out.with_extension("truth.json"));
            let channels = sim.channels();
            let truth = write_trace(&out, channels, six_axis, |row| sim.run(row))?;
            let json = serde_json::to_string_pretty(&truth)?;
            std::fs::write(&truth_path, json + "\n")
                .with_context(|| format!("writing {}", truth_path.display()))?;
            tracing::info!(
                samples = truth.samples,
                episodes = truth.episodes.len(),
                trace = %out.display(),
                truth = %truth_path.display(),
                "simulated"
            );
            Ok(())
        }
        Cmd::Calibrate {
            plan,
            session,
            out,
            schedule,
            simulate,
            config,
        } => calibrate(
            &plan,
            session.as_deref(),
            &out,
            schedule,
            simulate.as_deref(),
            &config,
        ),
        Cmd::Config { config } => {
            let (cfg, _) = load(&config)?;
            let mut stdout = std::io::stdout().lock();
            stdout.write_all(cfg.to_toml()?.as_bytes())?;
            Ok(())
        }
    }
}

/// Writes the samples `produce` hands to its sink as a replay trace at
/// `path`; the first write error stops the writing and is returned.
fn write_trace<T>(
    path: &Path,
    channels: usize,
    six_axis: bool,
    produce: impl FnOnce(&mut dyn FnMut(f64, &[f64])) -> T,
) -> Result<T> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut writer = TraceWriter::new(BufWriter::new(file), channels, six_axis)?;
    let mut failure = None;
    let produced = produce(&mut |t, r| {
        if failure.is_none() {
            failure = writer.row(t, r).err();
        }
    });
    if let Some(e) = failure {
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    writer
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(produced)
}

/// `haptic-node calibrate`.
fn calibrate(
    plan_path: &Path,
    session: Option<&Path>,
    out: &Path,
    schedule: bool,
    simulate: Option<&Path>,
    args: &ConfigArgs,
) -> Result<()> {
    use haptic_core::calibration::{Plan, Simulated, fit};
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("cannot read {}", plan_path.display()))?;
    let mut plan = Plan::from_toml(&text, &plan_path.display().to_string())?;
    // Fitted against the sensors as they are: without any calibration.
    let cfg = NodeConfig::load(args.config.as_deref(), &args.overrides)?;
    let setup = cfg.validate()?;
    let six_axis = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
    let mut stdout = std::io::stdout().lock();
    if schedule {
        writeln!(
            stdout,
            "t = 0 is the recording's first sample, the shell untouched at home"
        )?;
        for (i, (from, to)) in plan.schedule().iter().enumerate() {
            writeln!(
                stdout,
                "step {i:>3}: hold {from:>6.1} .. {to:>6.1} s   {}",
                plan.describe(i)
            )?;
        }
        return Ok(());
    }
    if let Some(path) = simulate {
        plan.simulate.get_or_insert(Simulated {
            seed: 1,
            sensors: haptic_core::sim::SensorErrors {
                gain_error: 0.03,
                cross_talk: 0.01,
                ..haptic_core::sim::SensorErrors::default()
            },
            rate_hz: 1000.0,
        });
        write_trace(path, setup.solver.channels(), six_axis, |row| {
            haptic_core::calibration::simulate(&plan, &setup, row)
        })??;
        tracing::info!(session = %path.display(), "simulated a calibration session");
        return Ok(());
    }
    let Some(session) = session else {
        anyhow::bail!("give the recorded session (or --schedule, or --simulate FILE)");
    };
    let file = File::open(session).with_context(|| format!("cannot open {}", session.display()))?;
    let mut reader = haptic_core::trace::TraceReader::new(
        BufReader::with_capacity(1 << 16, file),
        setup.solver.channels(),
        six_axis,
    )
    .with_context(|| format!("reading {}", session.display()))?;
    let mut rows = Vec::new();
    let mut readings = vec![0.0; setup.solver.channels()];
    while let Some(t) = reader
        .next_sample(&mut readings)
        .with_context(|| format!("reading {}", session.display()))?
    {
        rows.push((t, readings.clone()));
    }
    let fit = fit(&plan, &setup, rows.iter().map(|(t, r)| (*t, r.as_slice())))
        .with_context(|| format!("calibrating from {}", session.display()))?;
    for (i, s) in fit.steps.iter().enumerate() {
        let contact = s
            .contact_error_m
            .map(|e| {
                format!(
                    "   contact off by {:.2} {:.2} {:.2} mm",
                    e.x * 1e3,
                    e.y * 1e3,
                    e.z * 1e3
                )
            })
            .unwrap_or_default();
        writeln!(
            stdout,
            "step {i:>3}: residual {:.4} N {:.5} N m{contact}   ({})",
            s.force_n, s.moment_nm, s.what
        )?;
    }
    let (b, a) = (fit.accuracy_before_m * 1e3, fit.accuracy_after_m * 1e3);
    let summary = format!(
        "expected contact accuracy on the weighted steps (mean per axis): {:.2} {:.2} {:.2} mm calibrated, {:.2} {:.2} {:.2} mm before",
        a.x, a.y, a.z, b.x, b.y, b.z
    );
    writeln!(stdout, "{summary}")?;
    let comment = format!(
        "haptic-node calibrate {} {}\n{summary}\nsession bias (the tare learns it at every start): force {:.3?} N, moment {:.4?} N m",
        plan_path.display(),
        session.display(),
        fit.bias.force.as_slice(),
        fit.bias.moment.as_slice()
    );
    std::fs::write(out, fit.calibration.to_toml(&comment))
        .with_context(|| format!("writing {}", out.display()))?;
    writeln!(stdout, "wrote {}", out.display())?;
    Ok(())
}
