//! `flightrisk` command line; the commands live in [`flightrisk::cli`].

fn main() -> anyhow::Result<()> {
    flightrisk::cli::main()
}
