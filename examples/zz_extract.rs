use std::time::Instant;
use stf::core::extract::*;
use stf::core::io::*;
fn main() {
    let seq = Sequence::open("../shared/data/drop".as_ref()).unwrap();
    let mut p = ExtractParams::default();
    p.aggregate.epsilon = std::env::args()
        .nth(1)
        .map(|x| x.parse().unwrap())
        .unwrap_or(0.3);
    let src = DiskSource {
        sequence: &seq,
        options: ReadOptions::default(),
    };
    let t0 = Instant::now();
    let s = extract(&src, "x", &p, &|| {}).unwrap();
    println!("{} features in {:?}", s.features.len(), t0.elapsed());
}
