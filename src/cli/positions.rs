//! `relmo positions`: joint positions as JSON.

use std::io::Write;

use super::MotionInput;
use crate::mocap::load::all_trajectories;

/// Arguments of `relmo positions`.
#[derive(Debug, clap::Args)]
pub struct PositionsArgs {
    #[command(flatten)]
    input: MotionInput,
    /// Also print every ASF bone end point / BVH joint under its own name.
    #[arg(long)]
    all: bool,
}

/// Prints `{"fps": f, "joints": [names], "positions": [[[x, y, z] per joint] per frame]}` (metres).
pub fn run(args: &PositionsArgs) -> anyhow::Result<()> {
    let tr = if args.all {
        let loaded = args.input.load()?;
        let Some(motion) = loaded.motion() else {
            anyhow::bail!("--all lists a skeleton's joints; a C3D file has markers only");
        };
        let opts = args.input.options()?;
        let map = match loaded.format {
            crate::mocap::MocapFormat::Bvh => opts.joint_map.as_ref(),
            _ => None,
        };
        all_trajectories(motion, map)?
    } else {
        args.input.load_standard()?.into_trajectories()
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    serde_json::to_writer(&mut out, &tr)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}
