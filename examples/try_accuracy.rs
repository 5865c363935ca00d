use tiltcal::calibration::Stage;
use tiltcal::evaluate::{Evaluation, Method, evaluate};
use tiltcal::balance::BalanceVariant;
use tiltcal::experiment::*;
use tiltcal::fit::{FitOptions, LinearBaseline, fit};
use tiltcal::plan::Plan;
use tiltcal::sim::{ErrorModel, Turntable};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5);
    let real = args.get(2).map(|s| s == "real").unwrap_or(false);
    let plan = Plan::from_yaml("p", &std::fs::read_to_string("params/paper_plan.yaml").unwrap()).unwrap();
    let model = ErrorModel::default();
    let tt = if real { Turntable::REAL } else { Turntable::Ideal };
    let mut total = Evaluation::default();
    for seed in 0..seeds {
        let run = simulate_run(&plan, &model, tt, seed);
        let rows = fit_rows(&run.fit);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        if seed == 0 { eprintln!("harmonics {:?}", cal.file.tumble.as_ref().map(|t| (t.harmonics, t.cross_validation.clone()))); }
        let base = LinearBaseline::fit(&rows);
        total.merge(&evaluate(&cal, base.as_ref(), &test_rows(&run.test)));
    }
    let methods = [Method::Stage(Stage::Raw), Method::Stage(Stage::EfPf), Method::Stage(Stage::Tumble), Method::Balance(BalanceVariant::ThreePoint), Method::Balance(BalanceVariant::AllStations), Method::LinearBaseline];
    println!("ratio RMS/floor  dI | dT   : raw efpf tumble bal3 balAll lin12");
    for i in total.inclinations_deg() {
        let f = total.get(i, Method::Floor).unwrap();
        let mut line = format!("{i:8.3}  floor dI {:.2e} dT {:.2e} |", f.inclination.rms(), f.toolface.rms());
        for m in methods { if let Some(c) = total.get(i, m) { line += &format!(" {:.3}", c.inclination.rms() / f.inclination.rms()); } }
        line += " |";
        for m in methods { if let Some(c) = total.get(i, m) { line += &format!(" {:.3}", c.toolface.rms() / f.toolface.rms()); } }
        println!("{line}");
    }
}
#[allow(dead_code)]
fn _unused() {}
