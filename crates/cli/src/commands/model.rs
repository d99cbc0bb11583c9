//! `hava model ...`: inspect model configurations.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use hava::model::{ModelConfig, ModelSummary};

#[derive(Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub command: ModelCommand,
}

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Parameter counts and FLOPs per frame of both stages, per module.
    Summary(SummaryArgs),
}

#[derive(Args)]
pub struct SummaryArgs {
    /// Model config (TOML); the built-in default when omitted.
    pub config: Option<PathBuf>,
    /// Template mesh whose vertex count and edges size the network.
    #[arg(long, conflicts_with_all = ["vertices", "edges"])]
    pub template: Option<PathBuf>,
    /// Vertex count, without a template (FLAME: 5023).
    #[arg(long, default_value_t = 5023)]
    pub vertices: usize,
    /// Directed neighbour entries (twice the undirected edges), without a template
    /// (FLAME: 29990).
    #[arg(long, default_value_t = 29990)]
    pub edges: usize,
}

pub fn run(args: &ModelArgs) -> Result<()> {
    match &args.command {
        ModelCommand::Summary(summary) => run_summary(summary),
    }
}

fn run_summary(args: &SummaryArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => ModelConfig::load(path)?,
        None => ModelConfig::default(),
    };
    let (vertices, edges) = match &args.template {
        Some(path) => {
            let mesh = hava::mesh::Mesh::load(path)?;
            let csr = mesh
                .neighbours()
                .with_context(|| format!("{}: cannot build neighbour lists", path.display()))?;
            (mesh.num_vertices(), csr.num_directed_edges())
        }
        None => (args.vertices, args.edges),
    };
    println!("{}", ModelSummary::new(&config, vertices, edges));
    Ok(())
}
