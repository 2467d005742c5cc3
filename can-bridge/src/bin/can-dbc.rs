//! Prints the DBC of the frames we speak for the node ids of a configuration
//! (`can-dbc [CONFIG.toml]`; the embedded default without one).

use std::process::ExitCode;

fn main() -> ExitCode {
    let path = std::env::args().nth(1).map(std::path::PathBuf::from);
    match hil_core::Config::load(path.as_deref(), &[]) {
        Ok(config) => {
            print!("{}", can_bridge::codec::dbc(config.can.cart_node_id as u8, config.can.pendulum_node_id as u8));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("can-dbc: {e}");
            ExitCode::from(2)
        }
    }
}
