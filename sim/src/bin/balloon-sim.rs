//! `balloon-sim`: the simulator process. Being written.
fn main() {
    eprintln!("balloon-sim: not yet implemented");
    std::process::exit(1);
}
