//! ATI Net F/T: RDT over UDP, TCP 49151 and HTTP configuration (issue 3).
