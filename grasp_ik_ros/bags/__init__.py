"""rosbag2 example bags (MCAP and sqlite3) through ``rosbags``: the convention, reading and writing."""
