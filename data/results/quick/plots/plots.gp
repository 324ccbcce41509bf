set terminal pngcairo size 900,650 noenhanced font 'sans,11'
set key outside right
set grid

set output "c_tilde.png"
unset logscale
set logscale x
set title ""
set xlabel "strain eps"
set ylabel "C~(eps)"
plot "c_tilde.dat" index 0 using 1:2 with lines title "mu_p = 0, I = 0.000998", \
     "c_tilde.dat" index 1 using 1:2 with lines title "mu_p = 0, I = 0.00251", \
     "c_tilde.dat" index 2 using 1:2 with lines title "mu_p = 0, I = 0.00627", \
     "c_tilde.dat" index 3 using 1:2 with lines title "mu_p = 0, I = 0.0157", \
     "c_tilde.dat" index 4 using 1:2 with lines title "mu_p = 0, I = 0.039", \
     "c_tilde.dat" index 5 using 1:2 with lines title "mu_p = 0.02, I = 0.000999", \
     "c_tilde.dat" index 6 using 1:2 with lines title "mu_p = 0.02, I = 0.00251", \
     "c_tilde.dat" index 7 using 1:2 with lines title "mu_p = 0.02, I = 0.00629", \
     "c_tilde.dat" index 8 using 1:2 with lines title "mu_p = 0.02, I = 0.0157", \
     "c_tilde.dat" index 9 using 1:2 with lines title "mu_p = 0.02, I = 0.0391", \
     "c_tilde.dat" index 10 using 1:2 with lines title "mu_p = 0.3, I = 0.000999", \
     "c_tilde.dat" index 11 using 1:2 with lines title "mu_p = 0.3, I = 0.00251", \
     "c_tilde.dat" index 12 using 1:2 with lines title "mu_p = 0.3, I = 0.00628", \
     "c_tilde.dat" index 13 using 1:2 with lines title "mu_p = 0.3, I = 0.0158", \
     "c_tilde.dat" index 14 using 1:2 with lines title "mu_p = 0.3, I = 0.0392", \
     "c_tilde.dat" index 15 using 1:2 with lines title "mu_p = 2, I = 0.001", \
     "c_tilde.dat" index 16 using 1:2 with lines title "mu_p = 2, I = 0.00251", \
     "c_tilde.dat" index 17 using 1:2 with lines title "mu_p = 2, I = 0.00628", \
     "c_tilde.dat" index 18 using 1:2 with lines title "mu_p = 2, I = 0.0157", \
     "c_tilde.dat" index 19 using 1:2 with lines title "mu_p = 2, I = 0.0388", \
     "c_tilde.dat" index 20 using 1:2 with lines title "mu_p = 10, I = 0.001", \
     "c_tilde.dat" index 21 using 1:2 with lines title "mu_p = 10, I = 0.00251", \
     "c_tilde.dat" index 22 using 1:2 with lines title "mu_p = 10, I = 0.00628", \
     "c_tilde.dat" index 23 using 1:2 with lines title "mu_p = 10, I = 0.0156", \
     "c_tilde.dat" index 24 using 1:2 with lines title "mu_p = 10, I = 0.0386"

set output "collapse.png"
unset logscale
set logscale x
set title ""
set xlabel "eps / eps_v"
set ylabel "C~(eps)"
plot "collapse.dat" index 0 using 1:2 with lines title "mu_p = 0, I = 0.000998", \
     "collapse.dat" index 1 using 1:2 with lines title "mu_p = 0, I = 0.00251", \
     "collapse.dat" index 2 using 1:2 with lines title "mu_p = 0, I = 0.00627", \
     "collapse.dat" index 3 using 1:2 with lines title "mu_p = 0, I = 0.0157", \
     "collapse.dat" index 4 using 1:2 with lines title "mu_p = 0, I = 0.039", \
     "collapse.dat" index 5 using 1:2 with lines title "mu_p = 0.02, I = 0.000999", \
     "collapse.dat" index 6 using 1:2 with lines title "mu_p = 0.02, I = 0.00251", \
     "collapse.dat" index 7 using 1:2 with lines title "mu_p = 0.02, I = 0.00629", \
     "collapse.dat" index 8 using 1:2 with lines title "mu_p = 0.02, I = 0.0157", \
     "collapse.dat" index 9 using 1:2 with lines title "mu_p = 0.02, I = 0.0391", \
     "collapse.dat" index 10 using 1:2 with lines title "mu_p = 0.3, I = 0.000999", \
     "collapse.dat" index 11 using 1:2 with lines title "mu_p = 0.3, I = 0.00251", \
     "collapse.dat" index 12 using 1:2 with lines title "mu_p = 0.3, I = 0.00628", \
     "collapse.dat" index 13 using 1:2 with lines title "mu_p = 0.3, I = 0.0158", \
     "collapse.dat" index 14 using 1:2 with lines title "mu_p = 0.3, I = 0.0392", \
     "collapse.dat" index 15 using 1:2 with lines title "mu_p = 2, I = 0.001", \
     "collapse.dat" index 16 using 1:2 with lines title "mu_p = 2, I = 0.00251", \
     "collapse.dat" index 17 using 1:2 with lines title "mu_p = 2, I = 0.00628", \
     "collapse.dat" index 18 using 1:2 with lines title "mu_p = 2, I = 0.0157", \
     "collapse.dat" index 19 using 1:2 with lines title "mu_p = 2, I = 0.0388", \
     "collapse.dat" index 20 using 1:2 with lines title "mu_p = 10, I = 0.001", \
     "collapse.dat" index 21 using 1:2 with lines title "mu_p = 10, I = 0.00251", \
     "collapse.dat" index 22 using 1:2 with lines title "mu_p = 10, I = 0.00628", \
     "collapse.dat" index 23 using 1:2 with lines title "mu_p = 10, I = 0.0156", \
     "collapse.dat" index 24 using 1:2 with lines title "mu_p = 10, I = 0.0386"

set output "lever.png"
unset logscale
set logscale x
set logscale y
set title ""
set xlabel "I"
set ylabel "L"
plot "lever.dat" index 0 using 1:2:3 with yerrorlines title "mu_p = 0", \
     "lever.dat" index 1 using 1:2:3 with yerrorlines title "mu_p = 0.02", \
     "lever.dat" index 2 using 1:2:3 with yerrorlines title "mu_p = 0.3", \
     "lever.dat" index 3 using 1:2:3 with yerrorlines title "mu_p = 2", \
     "lever.dat" index 4 using 1:2:3 with yerrorlines title "mu_p = 10"

set output "eps_v.png"
unset logscale
set logscale x
set logscale y
set title ""
set xlabel "I"
set ylabel "eps_v"
plot "eps_v.dat" index 0 using 1:2:3 with yerrorlines title "mu_p = 0", \
     "eps_v.dat" index 1 using 1:2:3 with yerrorlines title "mu_p = 0.02", \
     "eps_v.dat" index 2 using 1:2:3 with yerrorlines title "mu_p = 0.3", \
     "eps_v.dat" index 3 using 1:2:3 with yerrorlines title "mu_p = 2", \
     "eps_v.dat" index 4 using 1:2:3 with yerrorlines title "mu_p = 10"

set output "chi.png"
unset logscale
set logscale x
set logscale y
set title "not shown: 5 runs without sliding contacts, chi = 0 or undefined (log axis)"
set xlabel "I"
set ylabel "chi (sliding fraction)"
plot "chi.dat" index 0 using 1:2:3 with yerrorlines title "mu_p = 0.02", \
     "chi.dat" index 1 using 1:2:3 with yerrorlines title "mu_p = 0.3", \
     "chi.dat" index 2 using 1:2:3 with yerrorlines title "mu_p = 2", \
     "chi.dat" index 3 using 1:2:3 with yerrorlines title "mu_p = 10"

set output "dissipation_ratio.png"
unset logscale
set logscale x
set logscale y
set title "not shown: the 5 runs at mu_p = 0 (log axis)"
set xlabel "mu_p"
set ylabel "D_slid / D_coll"
plot "dissipation_ratio.dat" index 0 using 1:2:3 with yerrorbars title "runs"

set output "mu.png"
unset logscale
set logscale x
set title ""
set xlabel "I"
set ylabel "mu"
plot "mu.dat" index 0 using 1:2:3 with yerrorlines title "mu_p = 0", \
     "mu.dat" index 1 using 1:2:3 with yerrorlines title "mu_p = 0.02", \
     "mu.dat" index 2 using 1:2:3 with yerrorlines title "mu_p = 0.3", \
     "mu.dat" index 3 using 1:2:3 with yerrorlines title "mu_p = 2", \
     "mu.dat" index 4 using 1:2:3 with yerrorlines title "mu_p = 10"

set output "phi.png"
unset logscale
set logscale x
set title ""
set xlabel "I"
set ylabel "phi"
plot "phi.dat" index 0 using 1:2:3 with yerrorlines title "mu_p = 0", \
     "phi.dat" index 1 using 1:2:3 with yerrorlines title "mu_p = 0.02", \
     "phi.dat" index 2 using 1:2:3 with yerrorlines title "mu_p = 0.3", \
     "phi.dat" index 3 using 1:2:3 with yerrorlines title "mu_p = 2", \
     "phi.dat" index 4 using 1:2:3 with yerrorlines title "mu_p = 10"

set output "phase_diagram.png"
unset logscale
set logscale x
set logscale y
set title "not shown: the 5 runs at mu_p = 0 (log axis)"
set xlabel "mu_p"
set ylabel "I"
plot "phase_diagram.dat" index 0 using 1:2 with points title "frictionless runs", \
     "phase_diagram.dat" index 1 using 1:2 with points title "sliding runs", \
     "phase_diagram.dat" index 2 using 1:2 with points title "rolling runs", \
     "phase_diagram.dat" index 3 using 1:2:3 with yerrorbars title "I_c (D_slid = D_coll)"

