"""Machinery shared by every flow algorithm: networks, flow sampler, buffer, chunk queue, phases, callbacks."""
