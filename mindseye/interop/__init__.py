"""Datasets in other formats: the LeRobot v3 export (:mod:`.lerobot_export`) and import (:mod:`.lerobot_import`)."""
