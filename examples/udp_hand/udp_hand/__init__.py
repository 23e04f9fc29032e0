"""An example hand driver for the ADROIT sim node: a hand that talks UDP on 127.0.0.1.

`udp_hand.hardware` is a fake hand (the mock physics paced to the wall clock) and
`udp_hand.driver` is the `HandDriver` that talks to it. `udp_hand.protocol` is the
packet format both share. docs/drivers.md walks through it.
"""
