/PROG  PALP_MV
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "palpate moves";
PROG_SIZE	= 0;
CREATE		= DATE 26-12-12  TIME 12:00:00;
MODIFIED	= DATE 26-12-12  TIME 12:00:00;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 0;
MEMORY_SIZE	= 0;
PROTECT		= READ_WRITE;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,*,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/MN
   1:  !NOT COMPILED HERE: load as ASCII ;
   2:  !(ASCII Upload option) or retype ;
   3:  !on the pendant. docs/real-cell.md ;
   4:  !Moves handed over by palp_srv.kl: ;
   5:  !PR[50] target, R[52] mm/sec, ;
   6:  !R[53] 0=FINE else CNT50, ;
   7:  !go when R[50]<>R[51], then R[51]=R[50] ;
   8:  UFRAME_NUM=8 ;
   9:  UTOOL_NUM=8 ;
  10:  R[51:PALP_DONE]=R[50:PALP_GO]    ;
  11:  LBL[1] ;
  12:  WAIT R[50:PALP_GO]<>R[51:PALP_DONE]    ;
  13:  IF R[53:PALP_TERM]<>0,JMP LBL[2] ;
  14:L PR[50:PALP_TGT] R[52:PALP_SPD]mm/sec FINE    ;
  15:  JMP LBL[3] ;
  16:  LBL[2] ;
  17:L PR[50:PALP_TGT] R[52:PALP_SPD]mm/sec CNT50    ;
  18:  LBL[3] ;
  19:  R[51:PALP_DONE]=R[50:PALP_GO]    ;
  20:  JMP LBL[1] ;
/POS
/END
