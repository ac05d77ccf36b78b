"""Entry point: rl-zoo3's record_video.py with the project's algorithms registered (see sb3_bdqn.zoo)."""

from sb3_bdqn.zoo import record_video_main

if __name__ == "__main__":
    record_video_main()
