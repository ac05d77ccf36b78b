from sb3_bdqn.ddqn.ddqn import DDQN

__all__ = ["DDQN"]
