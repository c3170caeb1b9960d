//! `balloon-autopilot`: the autopilot process (MAVLink 2 over UDP). Being written.
fn main() {
    eprintln!("balloon-autopilot: not yet implemented");
    std::process::exit(1);
}
