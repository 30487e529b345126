"""hrc-localizer: 3D hand localisation from UWB ranges, an IMU and two barometers, for HRC safety."""
__version__ = "0.1.0"
