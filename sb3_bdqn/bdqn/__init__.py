from sb3_bdqn.bdqn.bdqn import BDQN
from sb3_bdqn.bdqn.policies import BDQNPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["BDQN", "BDQNPolicy", "CnnPolicy", "MlpPolicy", "MultiInputPolicy"]
