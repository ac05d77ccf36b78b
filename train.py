"""Entry point: rl-zoo3's train.py with the project's algorithms registered (see sb3_bdqn.zoo)."""

from sb3_bdqn.zoo import train_main

if __name__ == "__main__":
    train_main()
