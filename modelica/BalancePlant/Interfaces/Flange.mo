within BalancePlant.Interfaces;
connector Flange "Rotational flange about the ankle axis; carries the angular velocity because pymoca cannot differentiate algebraic angles"
  BalancePlant.Units.Angle phi "absolute rotation angle of the flange";
  BalancePlant.Units.AngularVelocity w "absolute angular velocity of the flange";
  flow BalancePlant.Units.Torque tau "cut torque flowing into the component";
end Flange;
