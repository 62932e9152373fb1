//! The command-line settings shared by the pendulum and robot examples.
use pp::lspi::{DEFAULT_PVF_EIGENVECTORS, DEFAULT_PVF_NEIGHBOURS, DEFAULT_PVF_SAMPLES, ProtoValueParams};

/// `--pvf-samples`, `--pvf-neighbours`, `--pvf-eigenvectors` (the `pp_pvf` rows).
#[derive(clap::Args, Debug, Clone)]
pub struct PvfArgs {
    /// Subsample size of the proto-value basis (`pp_pvf`; default: the library's).
    #[arg(long = "pvf-samples", default_value_t = DEFAULT_PVF_SAMPLES)]
    pub samples: usize,
    /// Nearest neighbours per point of the proto-value graph (default: the library's).
    #[arg(long = "pvf-neighbours", default_value_t = DEFAULT_PVF_NEIGHBOURS)]
    pub neighbours: usize,
    /// Proto-value functions kept (default: the library's).
    #[arg(long = "pvf-eigenvectors", default_value_t = DEFAULT_PVF_EIGENVECTORS)]
    pub eigenvectors: usize,
}

impl PvfArgs {
    /// The basis's parameters (the library's default seed).
    pub fn params(&self) -> ProtoValueParams {
        ProtoValueParams::new().samples(self.samples).neighbours(self.neighbours).eigenvectors(self.eigenvectors)
    }
}

/// `--orthonormal-start`: where the orthonormal fit (the `pp_orthonormal` row) starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OrthonormalStart {
    /// The linear predictive projection (`Init::Linear`).
    Linear,
    /// `[I 0]`, as the plain fit.
    Identity,
    /// The search over starts (`FitParams::search`): `[I 0]`, the linear and TICA projections
    /// and random orthonormal starts screened on a subsample, the best fitted on all the data.
    Search,
    /// The paper's fit first, kept unless a screened start of the search beats it clearly
    /// (`Search::judge`).
    PaperFirst,
}

impl OrthonormalStart {
    /// `params` (an orthonormal fit) started as this value says.
    pub fn apply(self, params: pp::core::FitParams) -> pp::core::FitParams {
        match self {
            Self::Linear => params.init(pp::core::Init::Linear),
            Self::Identity => params,
            Self::Search => params.search(pp::core::Search::default().judge(None)),
            Self::PaperFirst => params.search(pp::core::Search::default().judge(pp::core::Judge::default())),
        }
    }
}
