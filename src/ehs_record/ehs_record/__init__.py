"""ehs_record: recording ehs runs - the recorder node (every topic into a rosbag2 bag, MCAP or
sqlite3, with the scenario and the resolved parameters) and bag I/O (a bag back as columns)."""
