"""The offboard pipeline's domain steps; workers call these and only move data in and out."""
