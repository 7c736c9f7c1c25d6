//! `aquabot bench ...`: every benchmark's command, printing what `aquabot-bench` measures as a
//! table, or with `--json` as one JSON object whose keys are the figures.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

use aquabot_optim::surrogate::variant_name;
use aquabot_spec::experiment::SurrogateVariant;
use aquabot_store::SqliteStore;

pub fn bench_surrogate(trials: usize, repeats: usize, json: bool) -> CliResult {
    let variants = [
        SurrogateVariant::FailureAware,
        SurrogateVariant::Aquabot,
        SurrogateVariant::Paper,
        SurrogateVariant::AuthorsCode,
    ];
    let times = aquabot_bench::surrogate::measure(&variants, trials, repeats);
    if json {
        let mut obj = serde_json::json!({"step_s_median": times[0].1, "trials": trials});
        for (v, t) in &times {
            obj[format!("{}_step_s_median", variant_name(*v))] = serde_json::json!(t);
        }
        println!("{obj}");
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["variant", "median step (s)", "target"]);
        for (v, s) in &times {
            let target = if *v == SurrogateVariant::default() { "<= 0.25 s (the default)" } else { "" };
            t.add_row([variant_name(*v).to_string(), format!("{s:.3}"), target.to_string()]);
        }
        println!("{t}");
        println!("(fit + inverse optimisation at {trials} trials, median of {repeats}, this machine's 2 cores)");
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench_optimisers(trials: i64, seeds: u64, methods: Option<String>, json: bool) -> CliResult {
    use aquabot_bench::optimisers;
    let methods: Vec<String> = match methods {
        Some(m) => m.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect(),
        None => optimisers::METHODS.iter().map(|s| s.to_string()).collect(),
    };
    let seed_list: Vec<u64> = (1..=seeds).collect();
    let results = optimisers::run(&methods, trials, &seed_list).map_err(CliError::bad)?;
    let (base, optimum) = optimisers::anchors();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let median = |v: &[f64]| {
        let mut w = v.to_vec();
        w.sort_by(|a, b| a.total_cmp(b));
        let n = w.len();
        if n == 0 {
            f64::NAN
        } else {
            0.5 * (w[(n - 1) / 2] + w[n / 2])
        }
    };
    if json {
        let mut obj =
            serde_json::json!({"trials": trials, "seeds": seeds, "base_expected": base, "optimum_expected": optimum});
        for r in &results {
            obj[&r.method] = serde_json::json!({
                "last10_expected": r.last10_expected,
                "last10_expected_mean": mean(&r.last10_expected),
                "recommendation_expected": r.recommendation_expected,
                "recommendation_expected_mean": mean(&r.recommendation_expected),
                "seconds": r.seconds,
            });
        }
        println!("{obj}");
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["method", "last 10: mean", "median", "recommendation: mean", "median", "seconds"]);
        for r in &results {
            t.add_row([
                r.method.clone(),
                format!("{:.2}", mean(&r.last10_expected)),
                format!("{:.2}", median(&r.last10_expected)),
                format!("{:.2}", mean(&r.recommendation_expected)),
                format!("{:.2}", median(&r.recommendation_expected)),
                format!("{:.1}", r.seconds),
            ]);
        }
        println!("{t}");
        println!(
            "(true expected value in s, failures at 60 s, over {seeds} seeds of {trials} trials; base speed {base:.2}, \
             optimum {optimum:.2}; lower is better)"
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench_policy(steps: usize, json: bool) -> CliResult {
    use aquabot_bc::bc::{cpu_has_bf16, prefers_bf16, BcConfig};
    use aquabot_bench::policy::{step_ms as bench_step_ms, with_decoder};
    use aquabot_spec::task::Decoder;
    // Each size as the `bc` policy runs it here (bf16 encoders where that is faster), and fp32.
    let (paper_cfg, default_cfg) = (BcConfig::paper(), BcConfig::cpu());
    let paper_fp32 = bench_step_ms(paper_cfg.clone(), steps, false);
    let default_fp32 = bench_step_ms(default_cfg.clone(), steps, false);
    let paper_bf16 = cpu_has_bf16().then(|| bench_step_ms(paper_cfg.clone(), steps, true));
    let default_bf16 = cpu_has_bf16().then(|| bench_step_ms(default_cfg.clone(), steps, true));
    let pick = |cfg: &BcConfig, fp32: f64, bf16: Option<f64>| match bf16 {
        Some(b) if prefers_bf16(cfg) => (b, "bf16"),
        _ => (fp32, "fp32"),
    };
    let (paper, paper_precision) = pick(&paper_cfg, paper_fp32, paper_bf16);
    let (default, default_precision) = pick(&default_cfg, default_fp32, default_bf16);
    // The other decoders as the policy runs them (the encoders' precision picked the same way).
    let as_run = |cfg: BcConfig, n: usize| bench_step_ms(cfg.clone(), n, prefers_bf16(&cfg));
    // The paper-size diffusion policy takes seconds a step on two cores: fewer steps of it.
    let diffusion = as_run(with_decoder(default_cfg.clone(), Decoder::Diffusion, false), steps);
    let diffusion_paper = as_run(with_decoder(paper_cfg.clone(), Decoder::Diffusion, true), steps.clamp(1, 5));
    let act = as_run(with_decoder(default_cfg.clone(), Decoder::Act, false), steps);
    let act_paper = as_run(with_decoder(paper_cfg.clone(), Decoder::Act, true), steps);
    let ddim = aquabot_spec::task::DiffusionSettings::default().inference_steps;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "paper_step_ms": paper,
                "default_step_ms": default,
                "paper_fp32_step_ms": paper_fp32,
                "default_fp32_step_ms": default_fp32,
                "paper_bf16_step_ms": paper_bf16,
                "default_bf16_step_ms": default_bf16,
                "paper_precision": paper_precision,
                "default_precision": default_precision,
                "diffusion_step_ms": diffusion,
                "paper_diffusion_step_ms": diffusion_paper,
                "diffusion_ddim_steps": ddim,
                "diffusion_horizon": aquabot_bench::policy::DIFFUSION_HORIZON,
                "act_step_ms": act,
                "paper_act_step_ms": act_paper,
                "act_chunk": aquabot_bench::policy::ACT_CHUNK,
                "threads": tch::get_num_threads(),
            })
        );
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["policy", "encoders", "median step (ms)", "target"]);
        let paper_name = "paper: 2 cameras at 224, ResNet-18 trunk, obs horizon 2".to_string();
        let default_name = format!("CPU default: 2 cameras at {}, quarter-width trunk", default_cfg.image);
        let ms = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
        t.add_row([paper_name.clone(), "fp32".into(), ms(Some(paper_fp32)), "<= 30 ms".into()]);
        t.add_row([paper_name, "bf16".into(), ms(paper_bf16), "<= 30 ms".into()]);
        t.add_row([default_name.clone(), "fp32".into(), ms(Some(default_fp32)), String::new()]);
        t.add_row([default_name, "bf16".into(), ms(default_bf16), String::new()]);
        let h = aquabot_bench::policy::DIFFUSION_HORIZON;
        t.add_row([
            format!("CPU default, diffusion (horizon {h}, {ddim} DDIM steps)"),
            "as run".into(),
            ms(Some(diffusion)),
            String::new(),
        ]);
        t.add_row([
            format!("paper trunk, diffusion at the original's U-Net ({ddim} DDIM steps)"),
            "as run".into(),
            ms(Some(diffusion_paper)),
            String::new(),
        ]);
        let c = aquabot_bench::policy::ACT_CHUNK;
        t.add_row([format!("CPU default, ACT (chunk {c})"), "as run".into(), ms(Some(act)), String::new()]);
        t.add_row([
            format!("paper trunk, ACT at the original's transformer (chunk {c})"),
            "as run".into(),
            ms(Some(act_paper)),
            String::new(),
        ]);
        println!("{t}");
        println!(
            "(one 10 Hz step: the newest frame per camera encoded, the earlier one from the cache; CPU, {} threads. \
             The bc policy runs the paper size in {paper_precision} ({paper:.1} ms) and the CPU default in \
             {default_precision} ({default:.1} ms) here; bf16 is measured only where the CPU computes it natively)",
            tch::get_num_threads()
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench_host(json: bool) -> CliResult {
    // The best of three: a busy moment only ever slows a measurement (run.sh once read 20 GFLOP/s
    // from one, 150-186 from the next ones).
    let gflops = (0..3).map(|_| aquabot_bench::train::reference_gflops()).fold(0.0, f64::max);
    if json {
        // What `aquabot train` trains in here (run.sh keeps a bf16 host's step times apart).
        let precision = aquabot_bc::bc::Precision::auto(aquabot_bc::bc::BcNet::default_device()).name();
        println!(
            "{}",
            serde_json::json!({ "reference_gflops": gflops, "threads": tch::get_num_threads(), "training_precision": precision })
        );
    } else {
        println!("512x512 fp32 matrix product: {gflops:.1} GFLOP/s ({} threads)", tch::get_num_threads());
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench_train(task: &Path, steps: usize, batch: usize, json: bool) -> CliResult {
    use aquabot_bc::bc_train::TrainConfig;
    use aquabot_spec::task::Decoder;
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let settings = &task.spec.training;
    let base = TrainConfig::from_spec(settings, 0).net;
    // What `aquabot train` uses here and, for the MLP, fp32 beside it where that differs and fp32
    // on NCHW frames (the training default before channels-last and bf16), all timed in
    // alternating rounds so that the ratios are paired against the host's drift.
    use aquabot_bc::bc::Precision;
    let precision = Precision::auto(aquabot_bc::bc::BcNet::default_device());
    let fp32 = Precision::Fp32;
    let reference_before = aquabot_bench::train::reference_gflops();
    let window = settings.window as usize;
    let mut rows = Vec::new();
    let (mut mlp_fp32, mut mlp_nchw, mut mlp_shared) = (None, None, None);
    for d in [Decoder::Mlp, Decoder::Diffusion, Decoder::Act] {
        // The MLP also in fp32 on NCHW frames with the operations split across the cores (the
        // default before #24), in today's precision with the operations split, and in fp32
        // where the default is bf16: in that order, as the rows are read back below.
        let mut variants = vec![(precision, true)];
        if d == Decoder::Mlp {
            variants.extend([(Precision::Fp32Nchw, false), (precision, false)]);
            if precision != fp32 {
                variants.push((fp32, true));
            }
        }
        let mut r = aquabot_bench::train::throughput(&base, d, &variants, batch, window, steps)
            .map_err(CliError::failed)?
            .into_iter();
        rows.extend(r.next());
        mlp_nchw = mlp_nchw.or(r.next());
        mlp_shared = mlp_shared.or(r.next());
        mlp_fp32 = mlp_fp32.or(r.next());
    }
    // Today's default against the NCHW fp32 baseline, same run.
    let speedup = rows.first().zip(mlp_nchw.as_ref()).map(|(a, b)| a.samples_per_s / b.samples_per_s);
    // The host's speed before and after, so a figure taken while it changed shows it.
    let reference_after = aquabot_bench::train::reference_gflops();
    if json {
        let per: serde_json::Map<String, serde_json::Value> =
            rows.iter().map(|r| (r.decoder.to_string(), serde_json::to_value(r).unwrap_or_default())).collect();
        println!(
            "{}",
            serde_json::json!({
                "reference_gflops": reference_before,
                "reference_gflops_after": reference_after,
                "batch": batch,
                "window": settings.window,
                "image": base.image,
                "encoder_width": base.width,
                "threads": tch::get_num_threads(),
                "precision": precision.name(),
                "samples_per_s": rows.first().map(|r| r.samples_per_s),
                "decoders": per,
                "mlp_fp32": mlp_fp32,
                "mlp_fp32_nchw": mlp_nchw,
                "mlp_shared_threads": mlp_shared,
                "mlp_speedup_vs_fp32_nchw": speedup,
            })
        );
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header([
            "decoder",
            "precision",
            "camera threads",
            "chunk",
            "samples/s",
            "frames/s",
            "with data (samples/s)",
            "step (ms)",
            "batch making (ms)",
        ]);
        for r in rows.iter().chain(&mlp_fp32).chain(&mlp_shared).chain(&mlp_nchw) {
            t.add_row([
                r.decoder.to_string(),
                r.precision.to_string(),
                if r.camera_threads { "yes" } else { "no" }.to_string(),
                r.action_horizon.to_string(),
                format!("{:.1}", r.samples_per_s),
                format!("{:.1}", r.images_per_s),
                format!("{:.1}", r.samples_per_s_with_data),
                format!("{:.1}", r.step_ms),
                format!("{:.1}", r.data_ms),
            ]);
        }
        println!("{t}");
        if let Some(x) = speedup {
            println!(
                "the MLP at the default: {x:.2}x the samples per second of fp32 on NCHW frames (the earlier default)"
            );
        }
        println!(
            "({}: trunk width {} at {}x{}, batch {batch} in clips of {}, median of {steps} steps; CPU, {} threads; \
             reference 512x512 matrix product {reference_before:.1} GFLOP/s before, {reference_after:.1} after)",
            task.path.display(),
            base.width,
            base.image,
            base.image,
            settings.window,
            tch::get_num_threads()
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn bench_self_learning(experiment: &Path, episodes: u32, seeds: u64, db: Option<PathBuf>, json: bool) -> CliResult {
    let exp = aquabot_spec::load_experiment(experiment).map_err(|e| CliError::BadInput(e.to_string()))?;
    let robots = aquabot_backends::for_rig(exp.rig.as_ref(), &aquabot_robot::RobotRequest::default())
        .map_err(CliError::failed)?;
    let tmp = tempdir_path();
    let db = db.unwrap_or_else(|| tmp.join("compare.db"));
    let rt = crate::cli::runtime_or_fail()?;
    let seeds: Vec<u64> = (1..=seeds).collect();
    let result = rt.block_on(async {
        let store = SqliteStore::open(&db).await?;
        let rows = aquabot_engine::workflows::compare::compare(&exp, &store, robots.as_ref(), episodes, &seeds).await;
        store.close().await;
        rows
    });
    let _ = std::fs::remove_dir_all(&tmp);
    match result {
        Ok(rows) => {
            if json {
                let mut obj = serde_json::json!({"rows": rows});
                for (name, _, _) in aquabot_engine::workflows::compare::METHODS {
                    let r: Vec<f64> = rows.iter().filter(|r| r.method == name).map(|r| r.reduction).collect();
                    obj[format!("{name}_mean_reduction")] =
                        serde_json::json!(r.iter().sum::<f64>() / r.len().max(1) as f64);
                }
                println!("{obj}");
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["method", "seed", "base mean (s)", "final mean (s)", "reduction", "best params"]);
                for r in &rows {
                    let p: Vec<String> = r.best_params.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
                    t.add_row([
                        r.method.clone(),
                        r.seed.to_string(),
                        format!("{:.2}", r.base_mean_s),
                        format!("{:.2}", r.final_mean_s),
                        format!("{:.0} %", 100.0 * r.reduction),
                        p.join(", "),
                    ]);
                }
                println!("{t}");
                println!("(final mean: the last 10 exploit trials of {episodes}; random search: its last 10 trials)");
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn bench_localisation(task: &Path, fixes: usize, seed: u64, json: bool) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    if fixes == 0 {
        return Err(CliError::bad("--fixes must be > 0"));
    }
    match aquabot_bench::localisation::measure(&task.spec.scene, fixes, seed) {
        Ok(b) => {
            if json {
                println!("{}", serde_json::to_string(&b).unwrap_or_default());
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["measurement", "value", "target"]);
                t.add_row(["position RMSE".to_string(), format!("{:.4} m", b.rmse_m), "<= 0.03 m".into()]);
                t.add_row(["largest error".to_string(), format!("{:.4} m", b.max_error_m), String::new()]);
                t.add_row([
                    format!("time per fix (two {}x{} frames, one core)", b.width, b.height),
                    format!("{:.2} ms (p95 {:.2})", b.fix_ms, b.fix_ms_p95),
                    "<= 10 ms".into(),
                ]);
                if let Some(cpu) = b.fix_cpu_ms {
                    t.add_row(["CPU time per fix".to_string(), format!("{cpu:.2} ms"), "<= 10 ms".into()]);
                }
                t.add_row([
                    "time per fix searching both full images".to_string(),
                    format!("{:.2} ms", b.full_search_fix_ms),
                    String::new(),
                ]);
                t.add_row([
                    "fixes good / degraded / none".to_string(),
                    format!("{} / {} / {}", b.good, b.degraded, b.none),
                    String::new(),
                ]);
                println!("{t}");
                println!("({} fixes over {:.0} simulated seconds)", b.fixes, b.sim_seconds);
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn bench_sim(task: &Path, seconds: f64, json: bool) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    match aquabot_bench::sim::measure(&task.spec.scene, seconds) {
        Ok(b) => {
            if json {
                println!("{}", serde_json::to_string(&b).unwrap_or_default());
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["measurement", "real-time factor", "target"]);
                t.add_row(["physics only".to_string(), format!("{:.0}x", b.physics_rtf), ">= 2000x".into()]);
                t.add_row([
                    format!("top + front cameras at {0}x{0}, 10 Hz", b.default_resolution),
                    format!("{:.1}x", b.cameras_default_rtf),
                    ">= 50x".into(),
                ]);
                t.add_row([
                    "top + front cameras at 224x224, 10 Hz".to_string(),
                    format!("{:.1}x", b.cameras_224_rtf),
                    ">= 10x".into(),
                ]);
                println!("{t}");
                println!("({} simulated seconds each, one core)", b.sim_seconds);
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn bench_engine(task: &Path, episodes: u32, json: bool) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let rt = crate::cli::runtime_or_fail()?;
    match rt.block_on(aquabot_bench::engine::measure(&task, episodes)) {
        Ok(b) => {
            if json {
                println!("{}", serde_json::to_string(&b).unwrap_or_default());
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["measurement", "value"]);
                t.add_row(["episodes per second".to_string(), format!("{:.2}", b.episodes_per_s)]);
                t.add_row(["episodes (successes)".to_string(), format!("{} ({})", b.episodes, b.successes)]);
                t.add_row(["simulated seconds per episode".to_string(), format!("{:.1}", b.mean_sim_s_per_episode)]);
                t.add_row(["cameras".to_string(), format!("top + front at {0}x{0}, 10 Hz", b.resolution)]);
                println!("{t}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn bench_workers(experiment: &Path, episodes: u32, n: u32, localisation: &str, json: bool) -> CliResult {
    use aquabot_spec::rig::LocalisationMode;
    let exp = aquabot_spec::load_experiment(experiment).map_err(|e| CliError::BadInput(e.to_string()))?;
    let mode = if localisation == "cameras" { LocalisationMode::Cameras } else { LocalisationMode::Emulated };
    let dir = tempdir_path();
    let rt = crate::cli::runtime_or_fail()?;
    let result = rt.block_on(aquabot_bench::workers::measure(&exp, episodes, n, mode, &dir));
    let _ = std::fs::remove_dir_all(&dir);
    let b = result.map_err(CliError::failed)?;
    if json {
        println!("{}", serde_json::to_string(&b).unwrap_or_default());
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["workers", "episodes per second", "last 20 trials' mean value (s)"]);
        t.add_row(["1".to_string(), format!("{:.3}", b.episodes_per_s_1), format!("{:.2}", b.last20_mean_1)]);
        t.add_row([b.n.to_string(), format!("{:.3}", b.episodes_per_s_n), format!("{:.2}", b.last20_mean_n)]);
        println!("{t}");
        println!(
            "({} trials each, localisation {}, one after the other on this machine: {:.2}x with {} workers)",
            b.episodes, b.localisation, b.speedup, b.n
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn tempdir_path() -> PathBuf {
    let p = std::env::temp_dir().join(format!("aquabot-compare-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&p);
    p
}

pub fn bench_mavlink(task: &Path, seconds: f64, json: bool) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    if seconds.is_nan() || seconds <= 0.5 {
        return Err(CliError::bad("--seconds must be > 0.5"));
    }
    let b = aquabot_bench::mavlink::measure(&task.spec.scene, seconds).map_err(CliError::failed)?;
    if json {
        println!("{}", serde_json::to_string(&b).unwrap_or_default());
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["measurement", "value"]);
        t.add_row([
            "command latency (send -> applied), p50 / p99 / max".to_string(),
            format!(
                "{:.1} / {:.1} / {:.1} ms",
                b.command_latency_ms_p50, b.command_latency_ms_p99, b.command_latency_ms_max
            ),
        ]);
        t.add_row(["commands timed / lost".to_string(), format!("{} / {}", b.commands, b.commands_lost)]);
        t.add_row(["ATTITUDE received".to_string(), format!("{:.1} Hz", b.telemetry_hz)]);
        println!("{t}");
    }
    Ok(ExitCode::SUCCESS)
}
