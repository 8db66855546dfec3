"""Rosbag2 bags (format version 9, ROS 2 Jazzy types, MCAP by default, or sqlite3).

writer.py records CDR bytes as received; reader.py reads a bag back (complete, or what a
killed recording left, via recovery.py); cdr.py reads the stamp that opens a message;
rosbags_internals.py holds the two places where rosbags offers no public API.
"""
