within BalancePlant.Components;
model SinePlatform "Support surface rotating about the ankle axis: angle = amplitude*sin(angular_frequency*time + phase)"
  import BalancePlant.Units;
  parameter Units.Angle amplitude = 0.017453292519943295 "rotation amplitude (the study: 1 deg)";
  parameter Units.AngularFrequency angular_frequency(min = 0) = 1 "angular frequency (the study: 1 rad/s)";
  parameter Units.Angle phase = 0 "phase of the sine at time 0";
  BalancePlant.Interfaces.Flange flange "the platform, to which the foot is fixed";
equation
  flange.phi = amplitude*sin(angular_frequency*time + phase);
  flange.w = amplitude*angular_frequency*cos(angular_frequency*time + phase);
end SinePlatform;
