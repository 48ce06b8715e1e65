//! Propagations per second of one benchmark transfer, scalar or batched, on one thread.
//!
//! ```text
//! cargo run --release -p moonhop-benches --bin throughput -- \
//!     --transfer a|b --mode scalar|batch|scalar-stm|batch-stm [--rtol 1e-12] [--batch 64] [--isa auto|portable|avx2|avx512]
//!     [--repeats 7] [--target-s 0.3] [--spread-deg 0]
//! ```
//!
//! Prints one JSON object: the median rate over the repeats (each repeat runs for about
//! `target-s` seconds), every repeat's rate, the accepted steps and the final `eci` state
//! (km, km/s) of the transfer, so that a caller can compute its final-position error against
//! a reference. `--rtol` sets `Tolerances::with_rtol`. `--spread-deg D` spreads the batch's
//! departure latitudes evenly over `lat ± D` (entry 0 keeps the transfer's own latitude, whose
//! final state is printed), so that lanes take different steps and are refilled at different
//! times; the steps printed are then the mean over the batch. The `-stm` modes propagate the
//! state with its STM (`final_state_stm`, `batch::final_states_stm`).

use moonhop_benches::cases;
use moonhop_core::Tolerances;
use moonhop_core::batch::{final_states_stm_with, final_states_with};
use moonhop_core::frames::se_rot_to_eci;
use moonhop_core::propagate::{final_state, final_state_stm};
use moonhop_ode::batch::Isa;
use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

struct Args {
    transfer: String,
    mode: String,
    rtol: f64,
    batch: usize,
    isa: Isa,
    repeats: usize,
    target_s: f64,
    spread_deg: f64,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        transfer: "a".into(),
        mode: "batch".into(),
        rtol: 1e-12,
        batch: 64,
        isa: Isa::detect(),
        repeats: 7,
        target_s: 0.3,
        spread_deg: 0.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let val = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{flag} {v}: {e}"));
        match flag.as_str() {
            "--transfer" => a.transfer = val,
            "--mode" => a.mode = val,
            "--rtol" => a.rtol = num(&val)?,
            "--batch" => a.batch = num(&val)? as usize,
            "--repeats" => a.repeats = num(&val)? as usize,
            "--target-s" => a.target_s = num(&val)?,
            "--spread-deg" => a.spread_deg = num(&val)?,
            "--isa" => {
                a.isa = match val.as_str() {
                    "auto" => Isa::detect(),
                    "portable" => Isa::Portable,
                    "avx2" => Isa::Avx2Fma,
                    "avx512" => Isa::Avx512,
                    other => return Err(format!("unknown isa {other}")),
                }
            }
            other => return Err(format!("unknown flag {other}")),
        }
    }
    if !["scalar", "batch", "scalar-stm", "batch-stm"].contains(&a.mode.as_str()) {
        return Err(format!("unknown mode {}", a.mode));
    }
    if a.batch == 0 || a.repeats == 0 {
        return Err("batch and repeats must be at least 1".into());
    }
    if !a.isa.is_available() {
        return Err(format!("this CPU lacks {}", a.isa.name()));
    }
    Ok(a)
}

/// Median rate (propagations/s) over `repeats` timed runs of `once` (which does `per_call`
/// propagations), each about `target_s` long.
fn measure(mut once: impl FnMut(), per_call: usize, repeats: usize, target_s: f64) -> (f64, Vec<f64>) {
    once(); // warm-up
    let t0 = Instant::now();
    once();
    let n = ((target_s / t0.elapsed().as_secs_f64().max(1e-9)) as usize).max(1);
    let mut rates: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..n {
                once();
            }
            (n * per_call) as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    let all = rates.clone();
    rates.sort_by(f64::total_cmp);
    (rates[rates.len() / 2], all)
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("throughput: {e}");
            return ExitCode::from(2);
        }
    };
    let all = cases();
    let Some(case) = all.iter().find(|c| c.name.starts_with(&format!("{}_", args.transfer))) else {
        eprintln!("throughput: unknown transfer {} (a or b)", args.transfer);
        return ExitCode::from(2);
    };
    let tol = Tolerances::with_rtol(args.rtol);
    let y0 = case.departure.state_se_rot();
    let stm = args.mode.ends_with("-stm");
    let (state, steps, median, rates) = if args.mode.starts_with("scalar") {
        let (s, st) = match final_state(&y0, case.tof_s, &tol) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("throughput: {e}");
                return ExitCode::from(1);
            }
        };
        let (m, r) = measure(
            || {
                if stm {
                    black_box(final_state_stm(black_box(&y0), black_box(case.tof_s), &tol).ok());
                } else {
                    black_box(final_state(black_box(&y0), black_box(case.tof_s), &tol).ok());
                }
            },
            1,
            args.repeats,
            args.target_s,
        );
        (s, st.accepted, m, r)
    } else {
        let n = args.batch;
        let y0s: Vec<[f64; 4]> = (0..n)
            .map(|k| {
                // Entry 0 at the transfer's latitude, the others spread over lat ± spread.
                let off =
                    if k == 0 || n == 1 { 0.0 } else { args.spread_deg * (2.0 * k as f64 / (n - 1) as f64 - 1.0) };
                let d = case.departure;
                d.with_lat((d.lat_rad + off.to_radians()).clamp(-FRAC_PI_2, FRAC_PI_2)).state_se_rot()
            })
            .collect();
        let tofs = vec![case.tof_s; n];
        let all = match final_states_with(args.isa, &y0s, &tofs, &tol) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("throughput: {e}");
                return ExitCode::from(1);
            }
        };
        let ok: Vec<_> = all.iter().filter_map(|r| r.as_ref().ok()).collect();
        if ok.len() < n {
            eprintln!("throughput: note: {} of {n} entries failed", n - ok.len());
        }
        let Some(Ok(first)) = all.first() else {
            eprintln!("throughput: the transfer itself failed: {:?}", all.first());
            return ExitCode::from(1);
        };
        let mean_steps = ok.iter().map(|(_, st)| st.accepted).sum::<usize>() / ok.len().max(1);
        let first = (first.0, moonhop_ode::Stats { accepted: mean_steps, ..first.1 });
        let (m, r) = measure(
            || {
                if stm {
                    black_box(final_states_stm_with(args.isa, black_box(&y0s), black_box(&tofs), &tol).ok());
                } else {
                    black_box(final_states_with(args.isa, black_box(&y0s), black_box(&tofs), &tol).ok());
                }
            },
            args.batch,
            args.repeats,
            args.target_s,
        );
        (first.0, first.1.accepted, m, r)
    };
    let e = se_rot_to_eci(case.tof_s, &state);
    let rates: Vec<String> = rates.iter().map(|r| format!("{r:.1}")).collect();
    println!(
        "{{\"transfer\": \"{}\", \"mode\": \"{}\", \"isa\": \"{}\", \"rtol\": {:e}, \"batch\": {}, \
         \"spread_deg\": {}, \"props_per_s\": {:.1}, \"rates\": [{}], \"steps\": {}, \"eci\": [{:.17e}, {:.17e}, \
         {:.17e}, {:.17e}]}}",
        args.transfer,
        args.mode,
        if args.mode.starts_with("scalar") { "scalar" } else { args.isa.name() },
        args.rtol,
        if args.mode.starts_with("scalar") { 1 } else { args.batch },
        args.spread_deg,
        median,
        rates.join(", "),
        steps,
        e[0],
        e[1],
        e[2],
        e[3]
    );
    ExitCode::SUCCESS
}
