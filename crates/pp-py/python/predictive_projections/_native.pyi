# Type stubs of the extension module (the Rust layer under the Python API).
from typing import Callable, List, Optional, Tuple, final

import numpy as np

__all__ = [
    "PredictiveProjectionError",
    "DEFAULT_MASS",
    "DEFAULT_TOLERANCE",
    "DEFAULT_MAX_EVALS",
    "DEFAULT_RESTARTS",
    "REWARD_LEAD_FACTOR",
    "default_fit_params",
    "default_search",
    "DEFAULT_DIRECTION_TOL",
    "DEFAULT_REWARD_WEIGHT",
    "DEFAULT_REWARD_START",
    "DEFAULT_OVERSAMPLING",
    "DEFAULT_EPSILON",
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_RIDGE",
    "VERSION",
    "NativeStateMap",
    "fit",
    "baseline",
    "principal_components",
    "objective",
    "state_map_from_json",
    "NativeRbfBasis",
    "NativeGreedyPolicy",
    "random_cover",
    "lstdq",
    "lspi",
    "rbf_basis_from_json",
    "policy_from_json",
    "NativeForestPolicy",
    "fqi",
    "forest_policy_from_json",
    "forest_policy_join",
    "DEFAULT_TREES",
    "DEFAULT_MIN_LEAF",
    "DEFAULT_REBUILDS",
    "DEFAULT_MAX_SWEEPS",
    "DEFAULT_FQI_TOLERANCE",
    "NativeEnv",
    "PAPER_NOISE_DIMS",
    "PAPER_NOISE_VAR",
    "rust_rollout",
    "grayscale",
]

VERSION: str
DEFAULT_MASS: float
DEFAULT_TOLERANCE: float
DEFAULT_MAX_EVALS: int
DEFAULT_RESTARTS: int
REWARD_LEAD_FACTOR: float
DEFAULT_DIRECTION_TOL: float
DEFAULT_REWARD_WEIGHT: float
DEFAULT_REWARD_START: bool
DEFAULT_OVERSAMPLING: int
DEFAULT_EPSILON: float
DEFAULT_MAX_ITERATIONS: int
DEFAULT_RIDGE: float
DEFAULT_TREES: int
DEFAULT_MIN_LEAF: int
DEFAULT_REBUILDS: int
DEFAULT_MAX_SWEEPS: int
DEFAULT_FQI_TOLERANCE: float
PAPER_NOISE_DIMS: int
PAPER_NOISE_VAR: float

class PredictiveProjectionError(ValueError): ...

@final
class NativeStateMap:
    @property
    def n_features(self) -> int: ...
    @property
    def n_components(self) -> int: ...
    @property
    def projection(self) -> np.ndarray: ...
    def to_json(self) -> str: ...
    def trace_json(self) -> Optional[str]: ...
    def stop_messages(self) -> Optional[Tuple[str, Optional[str], List[str]]]: ...
    def transform(self, x: np.ndarray) -> np.ndarray: ...
    def transform_one(self, x: np.ndarray) -> np.ndarray: ...
    def principal_axes(self, mapped: np.ndarray) -> NativeStateMap: ...

def state_map_from_json(s: str) -> NativeStateMap: ...
def default_fit_params(n_components: int) -> str: ...
def default_search() -> str: ...
def fit(
    states: np.ndarray,
    next_states: np.ndarray,
    actions: np.ndarray,
    params: str,
    *,
    init_matrix: Optional[np.ndarray] = None,
    rewards: Optional[np.ndarray] = None,
    observer: Optional[Callable[[int, int, float], bool]] = None,
) -> NativeStateMap: ...
def baseline(
    method: str,
    states: np.ndarray,
    next_states: np.ndarray,
    actions: np.ndarray,
    n_components: int,
    whitening: Optional[str] = None,
) -> NativeStateMap: ...
def principal_components(states: np.ndarray, n_components: int) -> NativeStateMap: ...
def objective(
    states: np.ndarray,
    next_states: np.ndarray,
    actions: np.ndarray,
    a: np.ndarray,
    *,
    params: str,
    whiten: bool,
) -> Tuple[float, np.ndarray]: ...

@final
class NativeRbfBasis:
    @property
    def sigma(self) -> float: ...
    @property
    def n_actions(self) -> int: ...
    @property
    def n_features(self) -> int: ...
    @property
    def n_basis_functions(self) -> int: ...
    @property
    def centres(self) -> np.ndarray: ...
    def __new__(cls, centres: np.ndarray, sigma: float, n_actions: int) -> NativeRbfBasis: ...
    @staticmethod
    def grid(levels: List[List[float]], sigma: float, n_actions: int) -> "NativeRbfBasis": ...
    def to_json(self) -> str: ...
    def features(self, z: np.ndarray, action_ids: np.ndarray) -> np.ndarray: ...

def rbf_basis_from_json(s: str) -> NativeRbfBasis: ...
def random_cover(points: np.ndarray, radius: float, seed: int) -> np.ndarray: ...

@final
class NativeGreedyPolicy:
    @property
    def weights(self) -> np.ndarray: ...
    @property
    def basis(self) -> NativeRbfBasis: ...
    @property
    def n_actions(self) -> int: ...
    def __new__(cls, basis: NativeRbfBasis, weights: np.ndarray) -> NativeGreedyPolicy: ...
    def to_json(self) -> str: ...
    def act(self, z: np.ndarray) -> int: ...
    def act_batch(self, z: np.ndarray) -> np.ndarray: ...
    def q_values(self, z: np.ndarray) -> np.ndarray: ...

def policy_from_json(s: str) -> NativeGreedyPolicy: ...

@final
class NativeForestPolicy:
    @property
    def n_actions(self) -> int: ...
    @property
    def n_features(self) -> int: ...
    @property
    def n_trees(self) -> int: ...
    def to_json(self) -> str: ...
    def act(self, z: np.ndarray) -> int: ...
    def act_batch(self, z: np.ndarray) -> np.ndarray: ...
    def q_values(self, z: np.ndarray) -> np.ndarray: ...

def forest_policy_from_json(s: str) -> NativeForestPolicy: ...
def forest_policy_join(policies: List[NativeForestPolicy]) -> NativeForestPolicy: ...
def fqi(
    z: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    z_next: np.ndarray,
    terminal: np.ndarray,
    n_actions: Optional[int],
    gamma: float,
    *,
    trees: int,
    min_leaf: int,
    rebuilds: int,
    max_sweeps: int,
    tolerance: float,
    seed: int,
) -> Tuple[NativeForestPolicy, List[Tuple[int, float, bool, float]]]: ...
def lstdq(
    z: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    z_next: np.ndarray,
    terminal: np.ndarray,
    basis: NativeRbfBasis,
    gamma: float,
    *,
    weights: Optional[np.ndarray],
    ridge: float,
) -> np.ndarray: ...
def lspi(
    z: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    z_next: np.ndarray,
    terminal: np.ndarray,
    basis: NativeRbfBasis,
    gamma: float,
    *,
    max_iterations: int,
    epsilon: float,
    ridge: float,
    init: Optional[np.ndarray],
) -> Tuple[NativeGreedyPolicy, str, List[np.ndarray]]: ...

@final
class NativeEnv:
    def __new__(
        cls, kind: str, noise_dims: int = PAPER_NOISE_DIMS, noise_var: float = PAPER_NOISE_VAR, mix_seed: int = 0
    ) -> NativeEnv: ...
    def __copy__(self) -> "NativeEnv": ...
    def __deepcopy__(self, memo: object) -> "NativeEnv": ...
    @property
    def n_actions(self) -> int: ...
    @property
    def n_features(self) -> int: ...
    @property
    def true_state_size(self) -> int: ...
    @property
    def frame_shape(self) -> Optional[Tuple[int, int]]: ...
    @property
    def mixing(self) -> Optional[np.ndarray]: ...
    def reset(self, seed: Optional[int] = None) -> np.ndarray: ...
    def step(self, action: int) -> Tuple[np.ndarray, float, bool, bool]: ...
    def true_state(self) -> Optional[np.ndarray]: ...
    def frame(self) -> Optional[np.ndarray]: ...
    def grey_frame(self) -> Optional[np.ndarray]: ...

def rust_rollout(
    kind: str,
    seed: int,
    actions: List[int],
    noise_dims: int = PAPER_NOISE_DIMS,
    noise_var: float = PAPER_NOISE_VAR,
    mix_seed: int = 0,
) -> Tuple[np.ndarray, List[float], List[bool]]: ...
def grayscale(frame: np.ndarray) -> np.ndarray: ...
