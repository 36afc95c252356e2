from sb3_dbc.objective_sac.arguments import resolve_objective
from sb3_dbc.objective_sac.objective_sac import ObjectiveSAC
from sb3_dbc.objective_sac.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, ObjectiveSACActor, ObjectiveSACPolicy

__all__ = [
    "CnnPolicy",
    "ObjectiveSACActor",
    "ObjectiveSACPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "ObjectiveSAC",
    "resolve_objective",
]
