from sb3_bdqn.su.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, SUPolicy
from sb3_bdqn.su.su import SU

__all__ = ["SU", "CnnPolicy", "MlpPolicy", "MultiInputPolicy", "SUPolicy"]
