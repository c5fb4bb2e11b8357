"""tello-record and tello-replay: the fleet flight recorder (MCAP) and its playback onto Zenoh."""
