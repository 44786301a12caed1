use sei_numerics::model_file::model_from_value;
use sei_numerics::freq::sigma_max_at;
use sei_numerics::{hinf_norm, HinfOptions};
fn main() {
    let names: Vec<String> = std::env::args().skip(1).collect();
    let v: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string("../../tests/data/hinf_battery.json").unwrap()).unwrap();
    for s in v { let name = s["name"].as_str().unwrap(); if !names.iter().any(|n| name.contains(n.as_str())) {continue;}
      let m = model_from_value(&s, usize::MAX).unwrap();
      let r = s["reference"]["gamma"].as_f64().unwrap(); let wr = s["reference"]["peak_rad_s"].as_f64().unwrap();
      let h = hinf_norm(&m.sys, &HinfOptions{verify_upper: false, ..Default::default()});
      println!("{name}: ref {r:.15e} at {wr:.15e}; sigma(ref peak) = {:.15e}", sigma_max_at(&m.sys, wr).unwrap());
      println!("  unverified {h:?}");
      let h = hinf_norm(&m.sys, &HinfOptions::default());
      println!("  verified {h:?}");
    }
}
