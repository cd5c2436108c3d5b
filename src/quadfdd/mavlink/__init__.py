"""MAVLink: the live stream of samples, links, which packets are the vehicle's, a recorded flight
replayed as a stream, live events told to the ground station.
"""
