within BalancePlant;
package Interfaces "Connectors"
end Interfaces;
