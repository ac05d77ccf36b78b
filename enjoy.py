"""Entry point: rl-zoo3's enjoy.py with the project's algorithms registered (see sb3_bdqn.zoo)."""

from sb3_bdqn.zoo import enjoy_main

if __name__ == "__main__":
    enjoy_main()
