//! Prints the seeded synthetic point cloud of a cluttered room
//! (`tandem::benchmark::cluttered_room`), one `x y z` per line: the data of
//! `problems/cluttered_room_qp.toml`, regenerated with
//! `cargo run --release --example cluttered_room > problems/data/cluttered_room.xyz`.

use std::io::Write;

fn main() -> std::io::Result<()> {
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    writeln!(out, "# tandem::benchmark::cluttered_room(7): x y z in m, world frame")?;
    for p in tandem::benchmark::cluttered_room(7) {
        writeln!(out, "{:.3} {:.3} {:.3}", p[0], p[1], p[2])?;
    }
    out.flush()
}
